import numpy as np
import pytest

from tsotan_dist.config import ConfigError, spec_from_dict
from tsotan_dist.mission import build_mission, release_times


def test_same_seed_same_mission():
    spec = spec_from_dict({"map": {"generator": "forest", "width": 20, "height": 20}, "robots": {"count": 3},
                           "tasks": {"initial": 4, "queued": 6}})
    a, b, c = build_mission(spec, 5), build_mission(spec, 5), build_mission(spec, 6)
    assert a.robots == b.robots and a.releases == b.releases
    assert (a.robots, a.releases) != (c.robots, c.releases)


def test_starts_and_tasks_are_free_and_distinct():
    spec = spec_from_dict({"map": {"generator": "random", "width": 16, "height": 16}, "robots": {"count": 5},
                           "tasks": {"initial": 6, "queued": 6}})
    setup = build_mission(spec, 1)
    cells = [r.start for r in setup.robots] + [t.cell for t in setup.releases]
    assert len(set(cells)) == len(cells)
    assert all(setup.grid.is_free(c) for c in cells)
    assert [t.release for t in setup.releases][:6] == [0] * 6
    assert all(t.release > 0 for t in setup.releases[6:])


def test_release_times_follow_the_probability():
    times = release_times(np.random.default_rng(0), 2000, 0.25)
    gaps = np.diff([0] + times)
    assert all(g >= 1 for g in gaps)
    assert 3.6 < gaps.mean() < 4.4    # geometric with p = 0.25 has mean 4


def test_explicit_robot_on_obstacle_is_rejected(tmp_path):
    (tmp_path / "t.map").write_text("type octile\nheight 1\nwidth 3\nmap\n.@.\n")
    spec = spec_from_dict({"map": {"file": "t.map"}, "robots": {"list": [{"id": "a", "start": [1, 0]}]}}, tmp_path)
    with pytest.raises(ConfigError, match="not a free cell"):
        build_mission(spec)


def test_a_config_task_on_an_obstacle_is_bad_input(tmp_path):
    (tmp_path / "t.map").write_text("type octile\nheight 1\nwidth 3\nmap\n.@S\n")
    tasks = {"list": [{"cell": [2, 0]}, {"cell": [1, 0]}]}
    spec = spec_from_dict({"map": {"file": "t.map"}, "robots": {"count": 1}, "tasks": tasks}, tmp_path)
    with pytest.raises(ConfigError, match=r"task \[1, 0\] is on an obstacle"):
        build_mission(spec)


def test_fault_for_unknown_robot_is_rejected():
    spec = spec_from_dict({"robots": {"count": 2}, "faults": [{"robot": "r9", "t": 3}]})
    with pytest.raises(ConfigError, match="unknown robot"):
        build_mission(spec)


def _starts_listed_afresh(spec, seed):
    """The starts as build_mission drew them before robot placement kept its pool: the free cells listed
    again for every robot (the draws the pool must reproduce exactly)."""
    import numpy as np
    from tsotan_dist.mission import load_grid
    rng, grid, taken, starts = np.random.default_rng(seed), load_grid(spec), set(), []
    entries = spec.robots.list or tuple(None for _ in range(spec.robots.count))
    for entry in entries:
        terrain = frozenset(entry.terrain if entry is not None and entry.terrain is not None else spec.robots.terrain)
        start = entry.start if entry is not None else None
        if start is None:
            free = [c for c in grid.free_cells(terrain) if c not in taken]
            start = free[int(rng.integers(len(free)))]
        if start in taken:
            return "two robots start at the same cell"
        taken.add(start)
        starts.append(start)
    return starts


def _starts(spec, seed):
    try:
        return [r.start for r in build_mission(spec, seed).robots]
    except ConfigError as error:
        assert "two robots start at" in str(error)
        return "two robots start at the same cell"


def test_robot_placement_draws_the_same_starts_as_listing_free_cells_for_each_robot(tmp_path):
    many = spec_from_dict({"map": {"generator": "warehouse", "width": 40, "height": 30}, "robots": {"count": 60}})
    (tmp_path / "s.map").write_text("type octile\nheight 3\nwidth 6\nmap\n..SS..\n.@SS@.\n..SS..\n")
    mixed = spec_from_dict({"map": {"file": "s.map"}, "robots": {"list": [
        {"id": "a"}, {"id": "w", "terrain": "S"}, {"id": "b", "start": [0, 0]}, {"id": "x", "terrain": "S"},
        {"id": "c"}, {"id": "y", "terrain": "S", "start": [2, 1]}, {"id": "d"}]}}, tmp_path)
    outcomes = []
    for spec in (many, mixed):
        for seed in range(6):
            outcomes.append(_starts(spec, seed))
            assert outcomes[-1] == _starts_listed_afresh(spec, seed)
    assert sum(isinstance(o, list) for o in outcomes) >= 8      # most draws place every robot
