from tsotan_dist.paths import validate_paths

from .helpers import agent, ascii_graph

OPEN = ascii_graph("""
.....
..@..
.....
""")


def kinds(violations):
    return sorted({v.kind for v in violations})


def test_valid_paths_have_no_violations():
    agents = [agent("a", OPEN, (0, 0), (4, 0)), agent("b", OPEN, (0, 2), (4, 2))]
    paths = [[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)], [(0, 2), (1, 2), (2, 2), (3, 2), (4, 2)]]
    assert validate_paths(agents, paths) == []


def test_wrong_start():
    assert kinds(validate_paths([agent("a", OPEN, (0, 0))], [[(1, 0)]])) == ["start"]


def test_empty_path():
    assert kinds(validate_paths([agent("a", OPEN, (0, 0))], [[]])) == ["empty"]


def test_obstacle():
    violations = validate_paths([agent("a", OPEN, (1, 1))], [[(1, 1), (2, 1), (3, 1)]])
    assert kinds(violations) == ["obstacle"] and violations[0].t == 1


def test_jump_beyond_speed():
    violations = validate_paths([agent("a", OPEN, (0, 0))], [[(0, 0), (2, 0)]])
    assert kinds(violations) == ["move"]
    fast = ascii_graph("""
.....
..@..
.....
""", speed=2)
    assert validate_paths([agent("a", fast, (0, 0))], [[(0, 0), (2, 0)]]) == []
    # A diagonal is not one move on a 4-connected graph.
    assert kinds(validate_paths([agent("a", OPEN, (0, 0))], [[(0, 0), (1, 1)]])) == ["move"]


def test_collision_kinds():
    a, b = agent("a", OPEN, (0, 0)), agent("b", OPEN, (2, 0))
    vertex = validate_paths([a, b], [[(0, 0), (1, 0)], [(2, 0), (1, 0)]])
    assert kinds(vertex) == ["collision"] and vertex[0].agents == ("a", "b") and vertex[0].t == 0
    a, b = agent("a", OPEN, (0, 0)), agent("b", OPEN, (1, 0))
    assert kinds(validate_paths([a, b], [[(0, 0), (1, 0)], [(1, 0), (0, 0)]])) == ["collision"]


def test_finished_paths_wait_at_their_end():
    a, b = agent("a", OPEN, (0, 0)), agent("b", OPEN, (3, 0))
    # a stops at (1, 0) at t = 1; b arrives there at t = 2.
    violations = validate_paths([a, b], [[(0, 0), (1, 0)], [(3, 0), (2, 0), (1, 0)]])
    assert kinds(violations) == ["collision"] and violations[0].t == 1
    assert validate_paths([a, b], [[(0, 0), (1, 0)], [(3, 0), (2, 0), (1, 0)]], upto=1) == []


def test_right_angle_following():
    graph = ascii_graph("""
...
...
""")
    for r, expected in ((0.4, ["collision"]), (0.3, [])):
        a, b = agent("a", graph, (0, 0), radius=r), agent("b", graph, (1, 0), radius=r)
        assert kinds(validate_paths([a, b], [[(0, 0), (1, 0)], [(1, 0), (1, 1)]])) == expected


def test_speed_two_step_through_a_waiting_robot():
    fast = ascii_graph("...", speed=2)
    a, b = agent("a", fast, (0, 0)), agent("b", fast, (1, 0))
    b_aside = ascii_graph("""
...
...
""", speed=2)
    assert kinds(validate_paths([a, b], [[(0, 0), (2, 0)], [(1, 0)]])) == ["collision"]
    c, d = agent("c", b_aside, (0, 0)), agent("d", b_aside, (1, 1))
    assert validate_paths([c, d], [[(0, 0), (2, 0)], [(1, 1)]]) == []


def test_goal_order():
    a = agent("a", OPEN, (0, 0), (2, 0), (1, 0))
    assert kinds(validate_paths([a], [[(0, 0), (1, 0), (2, 0)]])) == ["goal_order"]
    assert validate_paths([a], [[(0, 0), (1, 0), (2, 0), (1, 0)]]) == []
    assert validate_paths([a], [[(0, 0), (1, 0), (2, 0)]], check_goals=False) == []
    # A goal equal to the start counts at t = 0.
    assert validate_paths([agent("b", OPEN, (0, 0), (0, 0), (1, 0))], [[(0, 0), (1, 0)]]) == []


# -- motion "rotate" (validate_headings): 0 E, 1 S, 2 W, 3 N ------------------------------------------

def test_heading_moves_and_turns_pass():
    from tsotan_dist.paths.validator import validate_headings
    agents = [agent("a", OPEN, (0, 0), (0, 2))]
    paths = [[(0, 0), (0, 0), (0, 1), (0, 2), (0, 2)]]
    headings = [[0, 1, 1, 1, 2]]             # turn to S, forward twice, turn to W on the goal
    assert validate_headings(agents, paths, headings, [0]) == []


def test_heading_violations():
    from tsotan_dist.paths.validator import validate_headings
    one = [agent("a", OPEN, (0, 0), (1, 0))]
    # Moving east while facing south.
    assert kinds(validate_headings(one, [[(0, 0), (1, 0)]], [[1, 1]], [1])) == ["heading"]
    # Turning while moving.
    assert kinds(validate_headings(one, [[(0, 0), (1, 0)]], [[0, 1]], [0])) == ["heading"]
    # A half turn in one timestep.
    violations = validate_headings(one, [[(0, 0), (0, 0), (1, 0)]], [[2, 0, 0]], [2])
    assert kinds(violations) == ["heading"] and violations[0].t == 0
    # Moving backwards (facing west, ending one cell east).
    assert kinds(validate_headings(one, [[(0, 0), (1, 0)]], [[2, 2]], [2])) == ["heading"]
    # The wrong start heading, a heading list of the wrong length, a heading out of range.
    assert kinds(validate_headings(one, [[(0, 0), (1, 0)]], [[0, 0]], [1])) == ["start"]
    assert kinds(validate_headings(one, [[(0, 0), (1, 0)]], [[0]], [0])) == ["heading"]
    assert kinds(validate_headings(one, [[(0, 0), (1, 0)]], [[0, 4]], [0])) == ["heading"]
    # The cell checks still run: a vertex collision between two robots that only turn and move.
    two = [agent("a", OPEN, (0, 0), (1, 0)), agent("b", OPEN, (2, 0), (1, 0))]
    assert "collision" in kinds(validate_headings(two, [[(0, 0), (1, 0)], [(2, 0), (1, 0)]], [[0, 0], [2, 2]],
                                                  [0, 2]))
