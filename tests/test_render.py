import copy
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tsotan_dist.cli import main
from tsotan_dist.render import (ID_MIN_CELL_PX, LEGEND_LINE_PX, TITLE_PX, Mission, RenderError, default_cell_px,
                                frame_timesteps, legend_layout, render_gif, render_png, robot_colours, stride_for)

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "result-small.json"
CELL_PX = 20


@pytest.fixture
def result() -> dict:
    return json.loads(EXAMPLE.read_text())


def gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as gif:
        frames = []
        for index in range(gif.n_frames):
            gif.seek(index)
            frames.append(np.asarray(gif.convert("RGB"), dtype=int))
        return frames


def centre_patch(image: np.ndarray, cell: tuple[int, int], cell_px: int = CELL_PX) -> np.ndarray:
    """The 3x3 pixels around a cell's centre, ``[row, column, rgb]``."""
    x, y = cell
    cx, cy = int((x + 0.5) * cell_px), TITLE_PX + int((y + 0.5) * cell_px)
    return image[cy - 1:cy + 2, cx - 1:cx + 2]


def has_black(patch: np.ndarray) -> bool:
    return bool((patch.max(axis=-1) < 60).any())


def looks_like(patch: np.ndarray, rgba) -> bool:
    target = np.array(rgba[:3]) * 255
    return bool((np.abs(patch - target).max(axis=-1) < 40).any())


LEGEND = legend_layout(["r0", "r1", "r2"], 8 * CELL_PX)[0]   # the example's robots, under the map


def test_png_through_the_cli_has_the_map_size_plus_a_title_band(tmp_path, capsys):
    out = tmp_path / "mission.png"
    assert main(["render", str(EXAMPLE), "--out", str(out), "--cell-px", str(CELL_PX)]) == 0
    with Image.open(out) as image:
        assert image.format == "PNG"
        assert image.size == (8 * CELL_PX, 6 * CELL_PX + TITLE_PX + LEGEND * LEGEND_LINE_PX)
    assert f"wrote {out}" in capsys.readouterr().out


def test_default_cell_size_makes_a_50_by_50_map_about_600_px():
    assert default_cell_px(50, 50) == 12
    assert default_cell_px(512, 512) == 1
    assert default_cell_px(8, 6) == 40  # small maps are capped, not blown up


def test_gif_has_one_frame_per_timestep(tmp_path):
    out = tmp_path / "mission.gif"
    assert main(["render", str(EXAMPLE), "--out", str(out), "--cell-px", str(CELL_PX), "--fps", "5"]) == 0
    with Image.open(out) as gif:
        assert gif.format == "GIF"
        assert gif.size == (8 * CELL_PX, 6 * CELL_PX + TITLE_PX + LEGEND * LEGEND_LINE_PX)
        assert gif.n_frames == 11  # timesteps 0..10, the makespan


def test_gif_every_k_keeps_the_last_timestep(tmp_path, result):
    rendering = render_gif(result, tmp_path / "every3.gif", cell_px=4, every=3)
    assert frame_timesteps(10, 3) == [0, 3, 6, 9, 10]
    with Image.open(rendering.path) as gif:
        assert gif.n_frames == rendering.frames == 5


@pytest.mark.handmade_results     # a trimmed result: the renderer needs only some fields
def test_long_missions_get_an_automatic_stride_and_say_so(tmp_path, result, capsys):
    # r0 now paces along the top row until timestep 307. It must keep moving: Pillow merges identical
    # consecutive frames, and on a 2-px-a-cell picture the title's counter is cut off.
    result["robots"][0]["path"] += [[7, 0], [6, 0], [5, 0]] * 100
    path = tmp_path / "long.json"
    path.write_text(json.dumps(result))
    out = tmp_path / "long.gif"
    assert main(["render", str(path), "--out", str(out), "--cell-px", "2"]) == 0
    assert "every 2 timesteps" in capsys.readouterr().err
    with Image.open(out) as gif:
        assert gif.n_frames == len(frame_timesteps(307, 2)) == 155


def test_stride_grows_only_as_far_as_the_frame_cap_needs():
    assert stride_for(10, every=1, max_frames=300) == 1
    assert stride_for(10, every=4, max_frames=300) == 4
    for horizon in (299, 300, 301, 1000, 12345):
        stride = stride_for(horizon, max_frames=300)
        assert len(frame_timesteps(horizon, stride)) <= 300
        assert stride == 1 or len(frame_timesteps(horizon, stride - 1)) > 300


def test_a_failed_robot_gets_a_black_x_from_its_failure_on(tmp_path, result):
    # r1 fails at timestep 4 on cell (6, 4).
    frames = gif_frames(render_gif(result, tmp_path / "failed.gif", cell_px=CELL_PX).path)
    orange = robot_colours(3)[1]
    assert looks_like(centre_patch(frames[3], (6, 3)), orange) and not has_black(centre_patch(frames[3], (6, 3)))
    assert has_black(centre_patch(frames[4], (6, 4)))  # the X crosses the disc's centre
    assert has_black(centre_patch(frames[10], (6, 4)))  # and stays

    healthy = copy.deepcopy(result)
    healthy["robots"][1]["failed_at"] = None
    image = np.asarray(Image.open(render_png(healthy, tmp_path / "healthy.png", cell_px=CELL_PX).path)
                       .convert("RGB"), dtype=int)
    assert looks_like(centre_patch(image, (6, 4)), orange)
    assert not has_black(centre_patch(image, (6, 4)))
    failed = np.asarray(Image.open(render_png(result, tmp_path / "failed.png", cell_px=CELL_PX).path)
                        .convert("RGB"), dtype=int)
    assert has_black(centre_patch(failed, (6, 4)))


def test_task_stars_are_grey_when_pending_and_in_the_robot_colour_when_assigned(tmp_path, result):
    colours = robot_colours(3)
    # Without assignment records the online task t4 (released at 3) counts as r2's, which completed it.
    frames = gif_frames(render_gif(result, tmp_path / "fallback.gif", cell_px=CELL_PX).path)
    t4 = (5, 4)
    assert centre_patch(frames[2], t4).min() > 200  # not released yet: white floor
    assert looks_like(centre_patch(frames[3], t4), colours[2])

    result["events"] = [{"t": 3, "type": "assigned", "task": "t4", "robot": "r1"},
                        {"t": 4, "type": "assigned", "task": "t4", "robot": "r2"}]
    frames = gif_frames(render_gif(result, tmp_path / "events.gif", cell_px=CELL_PX).path)
    assert looks_like(centre_patch(frames[3], t4), colours[1])
    assert looks_like(centre_patch(frames[4], t4), colours[2])

    del result["events"]
    result["tasks"][4]["assigned_to"], result["tasks"][4]["assigned_at"] = "r2", 5
    frames = gif_frames(render_gif(result, tmp_path / "pending.gif", cell_px=CELL_PX).path)
    grey = np.array([0x9a, 0x9a, 0x9a])
    assert (np.abs(centre_patch(frames[3], t4) - grey).max(axis=-1) < 20).any()
    assert looks_like(centre_patch(frames[5], t4), colours[2])


def test_task_states_follow_release_assignment_completion_and_rejection(result):
    result["events"] = [{"t": 3, "type": "assigned", "task": "t4", "robot": "r1"},
                        {"t": 4, "kind": "assigned", "task": "t4", "robot": "r2"},
                        {"t": 4, "type": "accepted", "task": "t4"}]
    tasks = {task.id: task for task in Mission.from_result(result).tasks}
    t4 = tasks["t4"]
    assert [t4.state_at(t) for t in (2, 3, 4, 9, 10)] == [
        ("hidden", None), ("assigned", "r1"), ("assigned", "r2"), ("assigned", "r2"), ("done", "r2")]
    t5 = tasks["t5"]
    assert t5.state_at(4) == ("hidden", None) and t5.state_at(5) == ("rejected", None)
    assert tasks["t0"].state_at(0) == ("assigned", "r0")  # fallback: its completing robot


def test_mission_horizon_and_failed_paths(result):
    mission = Mission.from_result(result)
    assert mission.horizon == 10
    r1 = mission.robots[1]
    assert r1.failed_at == 4 and r1.cell_at(9) == (6, 4)
    assert not r1.has_failed(3) and r1.has_failed(4)
    # Motion after the failure is never drawn.
    result["robots"][1]["path"].append([6, 5])
    assert Mission.from_result(result).robots[1].path[-1] == (6, 4)


def test_robot_colours_are_distinct_and_never_grey():
    for count in (3, 9, 18, 40):
        colours = robot_colours(count)
        assert len(set(colours)) == count
        for r, g, b, _ in colours:
            assert max(r, g, b) - min(r, g, b) > 0.05 or max(r, g, b) == 1.0


@pytest.mark.parametrize("change, message", [
    (lambda r: r.update(schema="tsotan.result/0"), "schema"),
    (lambda r: r.pop("robots"), "'robots' must be a list"),
    (lambda r: r["robots"][0]["path"].append([8, 0]), r"robots\[0\].path\[8\].*outside"),
    (lambda r: r["robots"][0].update(path=[]), "non-empty"),
    (lambda r: r["robots"][1].update(id="r0"), "unique"),
    (lambda r: r["tasks"][0].update(completed_by="r9"), "unknown robot"),
    (lambda r: r["tasks"][0].update(released_at=-1), "released_at"),
    (lambda r: r["map"].update(rows=["..", "."]), "map"),
    (lambda r: r["map"].update(width=9), "map.width"),
])
def test_malformed_results_raise_render_error(result, change, message):
    change(result)
    with pytest.raises(RenderError, match=message):
        Mission.from_result(result)


def test_bad_input_exits_2_with_one_line(tmp_path, capsys, result):
    wrong_schema = tmp_path / "wrong.json"
    wrong_schema.write_text(json.dumps({**result, "schema": "tsotan.config/1"}))
    malformed = tmp_path / "malformed.json"
    malformed.write_text('{"schema": "tsotan.result/1",')
    cases = [
        ([str(tmp_path / "missing.json"), "--out", str(tmp_path / "a.png")], "cannot read"),
        ([str(wrong_schema), "--out", str(tmp_path / "a.png")], "schema"),
        ([str(malformed), "--out", str(tmp_path / "a.gif")], "not valid JSON"),
        ([str(EXAMPLE), "--out", str(tmp_path / "a.bmp")], ".gif or .png"),
        ([str(EXAMPLE), "--out", str(tmp_path / "nowhere" / "a.png")], "does not exist"),
    ]
    for argv, message in cases:
        assert main(["render", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "a.png").exists()


def test_help_works(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["render", "--help"])
    assert exit_.value.code == 0
    assert "--cell-px" in capsys.readouterr().out


def test_the_legend_keys_the_symbols_then_lists_robots_and_counts_those_that_do_not_fit():
    lines, entries = legend_layout([f"r{k}" for k in range(3)], 600)
    assert lines == 1 and [e.kind for e in entries] == ["pending", "done", "rejected", "failed"] + ["robot"] * 3
    lines, entries = legend_layout([f"r{k}" for k in range(200)], 600)
    robots = [e.label for e in entries if e.kind == "robot"]
    assert lines == 3 and robots == [f"r{k}" for k in range(len(robots))] and 0 < len(robots) < 200
    assert entries[-1].kind == "more" and entries[-1].label == f"+{200 - len(robots)} more"
    assert all(e.x_px + 12 + len(e.label) * 0.36 * LEGEND_LINE_PX <= 600 for e in entries)


def test_a_disc_carries_its_robots_number_on_large_cells(tmp_path, result):
    small = np.asarray(Image.open(render_png(result, tmp_path / "small.png", cell_px=CELL_PX).path).convert("RGB"))
    large = render_png(result, tmp_path / "large.png", cell_px=ID_MIN_CELL_PX).path
    large = np.asarray(Image.open(large).convert("RGB"))
    # r0's disc at its last cell: plain colour on small cells, with white strokes (its "0") on large ones.
    x, y = result["robots"][0]["path"][-1]
    def disc(image, cell_px):
        cx, cy = int((x + 0.5) * cell_px), TITLE_PX + int((y + 0.5) * cell_px)
        return image[cy - cell_px // 6:cy + cell_px // 6 + 1, cx - cell_px // 6:cx + cell_px // 6 + 1]
    assert (disc(large, ID_MIN_CELL_PX).min(axis=-1) > 230).any()
    assert not (disc(small, CELL_PX).min(axis=-1) > 230).any()
