"""The coordinator believes only state reports a robot could really have sent (coordinator/reports.py)."""

from coordinator.reports import ReportCheck, moves_needed
from tsotan_dist.graphs import RobotSpec
from tsotan_dist.maps import GridMap
from tsotan_dist.protocol import RobotState

GRID = GridMap.from_ascii("""
    ......
    .@....
    ......
""")


def _check() -> ReportCheck:
    return ReportCheck(GRID, (RobotSpec("r0", (0, 0)), RobotSpec("r1", (5, 2), speed=2, connectivity=8)))


def test_a_report_within_reach_is_believed_and_becomes_the_reference():
    check = _check()
    assert check.problem(RobotState("r0", 1, (1, 0)), clock_t=1) is None
    assert check.problem(RobotState("r0", 3, (3, 0)), clock_t=3) is None      # two moves in two timesteps
    assert check.problem(RobotState("r1", 1, (3, 0)), clock_t=1) is None      # speed 2, diagonal moves
    assert check.dropped == 0


def test_a_teleport_is_a_report_to_investigate_never_a_position():
    check = _check()
    assert check.problem(RobotState("r0", 1, (1, 0)), clock_t=1) is None
    assert "out of reach" in check.problem(RobotState("r0", 2, (5, 2)), clock_t=2)   # alone: dropped
    assert check.problem(RobotState("r0", 3, (1, 0)), clock_t=3) is None
    assert check.dropped == 1 and check.conflicts == {}


def test_two_reports_for_one_timestep_put_the_robot_in_conflict_whichever_came_first():
    for first, second in (((5, 2), (1, 0)), ((1, 0), (2, 0))):
        check = _check()
        check.problem(RobotState("r0", 1, first), clock_t=1)
        assert "two reports for t=1" in check.problem(RobotState("r0", 1, second), clock_t=1)
        assert set(check.conflicts) == {"r0"} and check.conflicts["r0"][0] == 1
        # From then on nothing it reports is believed.
        assert check.problem(RobotState("r0", 2, first), clock_t=2).startswith("taken out")
    check = _check()
    assert check.problem(RobotState("r0", 1, (1, 0)), clock_t=1) is None
    assert check.problem(RobotState("r0", 1, (1, 0)), clock_t=1) is None   # the same report again: no conflict
    assert check.conflicts == {}


def test_reports_from_the_future_the_past_or_an_obstacle_are_dropped():
    check = _check()
    assert "ahead of the clock" in check.problem(RobotState("r0", 2**40, (0, 0)), clock_t=4)
    assert check.problem(RobotState("r0", 4, (2, 0)), clock_t=4) is None
    assert "older" in check.problem(RobotState("r0", 3, (2, 0)), clock_t=4)
    assert "not free" in check.problem(RobotState("r0", 5, (1, 1)), clock_t=5)
    assert "not a robot" in check.problem(RobotState("r7", 1, (0, 0)), clock_t=1)


def test_an_anchor_moves_the_reference_after_a_resume():
    check = _check()
    check.anchor("r0", 40, (5, 2))
    assert check.problem(RobotState("r0", 41, (5, 1)), clock_t=41) is None


def test_moves_needed_is_manhattan_for_4_and_chebyshev_for_8():
    assert moves_needed((0, 0), (3, 2), 4) == 5 and moves_needed((0, 0), (3, 2), 8) == 3
