"""Missions across a network that misbehaves: the hub and each robot in a network namespace of its own
(scripts/netbed.py), started with the documented commands and credentials (`netbed.Deployment`). Skipped, with
the reason, where namespaces cannot be made; everything the bed creates is removed, also when a test fails.

One bed serves the module (each test its own mission and ports); each fault case's mission lasts its scenario
and 3 s more (`netbed.mission_text(last_at=...)`), so the module takes about as long as its scenarios."""

from __future__ import annotations

import itertools
import signal
import subprocess
import sys
import time
import uuid

import pytest

from launching import REPO, python_env

sys.path.insert(0, str(REPO / "scripts"))
from netbed import _ECHO, Deployment, NetBed, checks, mission_text  # noqa: E402

WHY = NetBed.available()
pytestmark = [pytest.mark.zenoh, pytest.mark.slow,
              pytest.mark.skipif(WHY is not None, reason=f"no network test bed here: {WHY}")]

TICK_S = 0.1
PORTS = itertools.count(7450, 2)     # a fresh hub port (and the relay's, one above) per test


@pytest.fixture(scope="module")
def bed():
    with NetBed(["hub", "r0", "r1"], net=77 + uuid.uuid4().int % 100) as made:
        yield made


def deployed(bed, tmp_path, *, lasts_s: float | None, relay: tuple[float, float] | None = None) -> Deployment:
    """Two robots, four tasks at once and (with `lasts_s`) one more released then."""
    config = mission_text(robots=2, initial=4, queued=0 if lasts_s else 4, probability=0.2, tick_s=TICK_S,
                          last_at=None if lasts_s is None else round(lasts_s / TICK_S))
    return Deployment(bed, tmp_path, config, ["r0", "r1"], cwd=REPO, env=python_env(), relay=relay,
                      port=next(PORTS), watch=False)


def finished(deployment: Deployment) -> dict:
    result = deployment.finish(timeout_s=120)
    assert result["completed"], result["stopped_reason"]
    assert checks(result) == {"completed": True, "lost": 0, "twice": 0, "violations": 0}
    return result


def events_of(result: dict, kind: str, robot: str) -> list[dict]:
    return [event for event in result["events"] if event["type"] == kind and event.get("robot") == robot]


def test_the_bed_connects_partitions_and_heals(bed):
    listener = subprocess.Popen(bed.command("hub", [sys.executable, "-c", _ECHO.format(bed.address("hub"), 9000)]))
    try:
        deadline = time.monotonic() + 10
        while not bed.reaches("r0", "hub", 9000):
            assert time.monotonic() < deadline, "the listener never came up"
        bed.partition("r0")
        assert not bed.reaches("r0", "hub", 9000, timeout_s=0.5)
        bed.heal("r0")
        assert bed.reaches("r0", "hub", 9000, timeout_s=2.0)
    finally:
        listener.kill()
        listener.wait()


def test_a_mission_over_50_ms_plus_minus_10_ms_robot_links(bed, tmp_path):
    with deployed(bed, tmp_path, lasts_s=None, relay=(50, 10)) as deployment:
        result = finished(deployment)
    assert all(robot["failed_at"] is None for robot in result["robots"])


def test_a_robot_partitioned_for_5_s_is_seen_failed_and_rejoins(bed, tmp_path):
    with deployed(bed, tmp_path, lasts_s=5 + 3) as deployment:
        bed.partition("r1")
        time.sleep(5.0)           # the scenario: a 5 s partition (the checks below read the result, not time)
        bed.heal("r1")
        result = finished(deployment)
    assert events_of(result, "robot_failed", "r1") and events_of(result, "robot_rejoined", "r1")


def test_the_coordinators_link_partitioned_for_3_s(bed, tmp_path):
    with deployed(bed, tmp_path, lasts_s=3 + 3) as deployment:
        bed.partition("hub")
        time.sleep(3.0)           # the scenario: the hub cut off for 3 s
        bed.heal("hub")
        result = finished(deployment)
    assert all(robot["failed_at"] is None for robot in result["robots"]), "a robot did not come back"


def test_a_one_way_stall_of_the_hubs_messages_for_3_s(bed, tmp_path):
    with deployed(bed, tmp_path, lasts_s=3 + 3, relay=(0, 0)) as deployment:
        deployment.relay.send_signal(signal.SIGUSR1)     # hub -> robots held in the relay
        time.sleep(3.0)
        deployment.relay.send_signal(signal.SIGUSR1)     # and let through again
        finished(deployment)


def test_a_robot_link_flapping_down_and_up_every_second_for_20_s(bed, tmp_path):
    with deployed(bed, tmp_path, lasts_s=20 + 3) as deployment:
        for _ in range(10):
            bed.partition("r1")
            time.sleep(1.0)
            bed.heal("r1")
            time.sleep(1.0)
        result = finished(deployment)
    # However often r1 was lost and back, what the result holds is a mission a robot can have done.
    assert events_of(result, "robot_failed", "r1")
