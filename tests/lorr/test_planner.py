"""The heading-aware PIBT: every answer valid (asserted by the independent replay), goals reached."""

import numpy as np
from hypothesis import given, settings, strategies as st

from tsotan_dist.lorr.check import check_output
from tsotan_dist.lorr.output import RunLog, to_json
from tsotan_dist.lorr.planner import HeadingPIBT
from tsotan_dist.lorr.problem import LorrMap, LorrProblem
from tsotan_dist.paths.heading import HeadingDistances, HeadingGrid


def problem_of(free, rows, cols, starts):
    grid = LorrMap("h", rows, cols, np.asarray(free, dtype=bool))
    return LorrProblem("H", grid, tuple(starts), ((starts[0],),), 1.0, "2024 LoRR", None)


def drive(problem, goals_of, steps, seed=0):
    """Run the planner alone (no tasks) and log its actions; returns the log and the final cells."""
    grid = HeadingGrid(problem.map.free, problem.map.rows, problem.map.cols)
    planner = HeadingPIBT(grid, HeadingDistances(grid), problem.team_size, np.random.default_rng(seed))
    cells, headings = list(problem.starts), [0] * problem.team_size
    log = RunLog(problem.team_size)
    for t in range(steps):
        actions = planner.plan(cells, headings, goals_of(t, cells))
        for r, a in enumerate(actions):
            cells[r], headings[r] = grid.step(cells[r], headings[r], a)
            log.actual[r].append(a)
            log.planned[r].append(a)
    return log, cells


def moves_valid(problem, log):
    data = to_json(problem, log)
    for key in ("actualSchedule", "plannerSchedule", "events", "tasks"):
        del data[key]                                  # no tasks here: the replay checks the moves
    report = check_output(problem, data)
    assert report.ok, report.errors


def test_single_robot_takes_a_shortest_route():
    free = [True] * 25
    problem = problem_of(free, 5, 5, [0])
    grid = HeadingGrid(np.array(free), 5, 5)
    need = HeadingDistances(grid).distance(0, 0, 24)
    log, cells = drive(problem, lambda t, c: [24], need)
    assert cells == [24]
    moves_valid(problem, log)


def test_robots_swap_corners_of_an_open_room():
    free = [True] * 16
    problem = problem_of(free, 4, 4, [0, 3, 12, 15])
    goals = [15, 12, 3, 0]
    log, cells = drive(problem, lambda t, c: goals, 60)
    moves_valid(problem, log)
    assert cells == goals


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 7), st.integers(3, 7), st.integers(0, 2**31), st.data())
def test_random_crowds_stay_valid(rows, cols, seed, data):
    rng = np.random.default_rng(seed)
    free = rng.random(rows * cols) > 0.2
    cells = np.flatnonzero(free)
    n = data.draw(st.integers(1, max(1, len(cells))))
    starts = rng.permutation(cells)[:n].tolist()
    problem = problem_of(free, rows, cols, starts)
    goals = [rng.permutation(cells)[:n].tolist() for _ in range(4)]
    log, _ = drive(problem, lambda t, c: [g if i % 3 else -1 for i, g in enumerate(goals[t // 10])], 40, seed)
    moves_valid(problem, log)


def test_a_robot_without_task_leaves_a_dead_end_for_the_robot_whose_errand_it_is():
    # .@@@@   robot 1 (no task) stands in the dead end (0,0), robot 0's goal; a robot in a dead end can
    # .....   only be pushed out through the cell of the robot pushing it, so without a way out
    # .....   robot 0 would wait for ever.
    rows = [".@@@@", ".....", "....."]
    free = [ch == "." for row in rows for ch in row]
    problem = problem_of(free, 3, 5, [14, 0])
    log, cells = drive(problem, lambda t, c: [0, -1] if c[0] != 0 else [-1, -1], 40)
    moves_valid(problem, log)
    assert cells[0] == 0
