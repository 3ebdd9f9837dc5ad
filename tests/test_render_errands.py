"""`tsotan render` draws a task of several errands as its chain, with its progress visible."""

import pytest

from tsotan_dist.render import Mission, RenderError, _Scene, render_gif, robot_colours

from test_render import CELL_PX, centre_patch, gif_frames, looks_like, result  # noqa: F401 (fixture)


def _with_errands(result):
    # t4 (r2's, released at 3): first (4, 2), reached at 7 as r2 passes it, then (5, 4), reached at 10.
    task = result["tasks"][4]
    task.update(cell=[4, 2], errands=[{"cell": [4, 2], "reached_at": 7}, {"cell": [5, 4], "reached_at": 10}])
    return result


def test_the_star_moves_along_the_chain_as_errands_are_reached(tmp_path, result):
    frames = gif_frames(render_gif(_with_errands(result), tmp_path / "errands.gif", cell_px=CELL_PX).path)
    colour = robot_colours(3)[2]
    first, second = (4, 2), (5, 4)
    assert centre_patch(frames[2], first).min() > 200 and centre_patch(frames[2], second).min() > 200  # not out yet
    # Before its first errand: the star on it, a dot on the next one, both in r2's colour.
    assert looks_like(centre_patch(frames[4], first), colour) and looks_like(centre_patch(frames[4], second), colour)
    assert looks_like(centre_patch(frames[8], second), colour)
    # Between the two: a ring on the first (r2's trail runs over its centre, so read the artists), the
    # star on the second; once done, the hollow star on the last errand and no chain.
    mission = Mission.from_result(result)
    scene = _Scene(mission, CELL_PX, False)
    scene.show(8)
    assert scene.reached.get_offsets().tolist() == [list(first)] and len(scene.ahead.get_offsets()) == 0
    assert list(second) in scene.open_tasks.get_offsets().tolist() and len(scene.chains.get_segments()) == 1
    scene.show(10)
    assert list(second) in scene.done_tasks.get_offsets().tolist() and len(scene.chains.get_segments()) == 0
    track = mission.tasks[4]
    assert track.errands == (first, second) and [track.reached_by(t) for t in (6, 7, 10)] == [0, 1, 2]


def test_a_one_errand_result_draws_as_before(tmp_path, result):
    before = gif_frames(render_gif(result, tmp_path / "plain.gif", cell_px=CELL_PX).path)
    result["tasks"][0]["errands"] = [{"cell": [4, 0], "reached_at": 4}]   # one errand written out: the same task
    after = gif_frames(render_gif(result, tmp_path / "spelled.gif", cell_px=CELL_PX).path)
    assert all((a == b).all() for a, b in zip(before, after)) and len(before) == len(after)


@pytest.mark.parametrize("errands, message", [
    ([], "non-empty list"),
    ([[4, 2]], r"errands\[0\] must be an object"),
    ([{"cell": [99, 2], "reached_at": 7}], r"errands\[0\].cell"),
    ([{"cell": [4, 2], "reached_at": -1}], r"errands\[0\].reached_at"),
])
def test_malformed_errands_raise_render_error(result, errands, message):
    result["tasks"][4]["errands"] = errands
    with pytest.raises(RenderError, match=message):
        Mission.from_result(result)
