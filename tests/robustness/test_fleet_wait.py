"""The coordinator's wait for a fleet: a progress line while robots come up, and the deadline kept (no Zenoh)."""

from __future__ import annotations

from coordinator import service


class ArrivingPresence:
    """Robots come up one per `wait_for` call, as their liveliness tokens would."""

    def __init__(self, arriving: list[str]) -> None:
        self._arriving = list(arriving)
        self._up: set[str] = set()

    @property
    def alive(self) -> frozenset[str]:
        return frozenset(self._up)

    def wait_for(self, robot_ids, timeout):
        if self._arriving:
            self._up.add(self._arriving.pop(0))
        return set(robot_ids) <= self._up


def test_progress_lines_count_the_robots_up(monkeypatch):
    monkeypatch.setattr(service, "PROGRESS_S", 0.0)
    lines: list[str] = []
    assert service._wait_for_robots(ArrivingPresence(["a", "b", "c"]), ["a", "b", "c"], 5.0, lines.append)
    assert lines == ["robots up: 1/3", "robots up: 2/3"]


def test_a_robot_that_never_comes_gives_up_at_the_deadline():
    lines: list[str] = []
    assert not service._wait_for_robots(ArrivingPresence(["a"]), ["a", "b"], 0.05, lines.append)
    assert lines[-1] == "robots up: 1/2"


def test_a_stop_ends_the_wait_at_once():
    stops = iter([False, False, True])
    # The stop (Ctrl-C, SIGTERM) is seen at the third look: the wait gives up at once, long before its
    # hour, and the caller writes the result of a mission that did not start (coordinator/service.py).
    assert service._wait_for_robots(ArrivingPresence(["a"]), ["a", "b"], 3600.0, None, lambda: next(stops)) is False
