import math

import pytest

from tsotan_dist.paths import DeadlockDetector, make_planner, run_windowed, validate_paths

from .helpers import agent, ascii_graph


def test_no_progress_for_patience_windows_is_a_deadlock():
    detector = DeadlockDetector(patience_windows=2)
    assert detector.update({"a": (2, 5.0), "b": (1, 3.0)}) == frozenset()
    assert detector.update({"a": (2, 5.0), "b": (1, 2.0)}) == frozenset()
    assert detector.update({"a": (2, 6.0), "b": (1, 2.0)}) == {"a"}
    assert detector.update({"a": (2, 6.0), "b": (1, 2.0)}) == {"b"}   # "a" is not reported twice
    assert detector.deadlocked == {"a", "b"}
    assert detector.update({"a": (1, 9.0), "b": (1, 2.0)}) == frozenset()   # a reached a goal
    assert detector.deadlocked == {"b"}


def test_pacing_back_and_forth_is_not_progress():
    detector = DeadlockDetector(patience_windows=2)
    judged = [detector.update({"a": (1, d)}) for d in (5.0, 4.0, 5.0, 4.0, 5.0)]
    assert judged == [frozenset(), frozenset(), frozenset(), {"a"}, frozenset()]


def test_forget_drops_an_agent():
    detector = DeadlockDetector(patience_windows=1)
    detector.update({"a": (1, 3.0)})
    assert detector.update({"a": (1, 3.0)}) == {"a"}
    detector.forget("a")
    assert detector.deadlocked == frozenset()
    assert detector.update({"a": (1, 3.0)}) == frozenset()   # a fresh start


def test_patience_must_be_positive():
    with pytest.raises(ValueError):
        DeadlockDetector(0)


@pytest.mark.parametrize("name", ("cbs", "pbs"))
def test_swap_in_a_dead_end_corridor_is_detected(name):
    graph = ascii_graph("......")
    agents = [agent("a", graph, (0, 0), (5, 0)), agent("b", graph, (5, 0), (0, 0))]
    result = run_windowed(agents, make_planner(name, time_limit_s=math.inf, node_limit=200), window=10, horizon=5,
                          deadlock=DeadlockDetector(patience_windows=2))
    assert not result.completed
    assert sorted(result.deadlocked) == ["a", "b"]
    assert len(result.window_times_s) <= 4, "the run stops once every unfinished agent is deadlocked"
    assert validate_paths(agents, result.paths, check_goals=False) == []
