"""`tsotan view` and `tsotan launch --view` from the command line."""

import json
import re
import subprocess
import urllib.request

import pytest

from tsotan_dist.cli import main

from launching import REPO, TSOTAN, python_env, view_url, wait_for_line


def _get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as response:
        return json.loads(response.read())


@pytest.mark.parametrize("args, words", [((), "give --mission NAME"),
                                         (("missing.json",), "no such file: missing.json"),
                                         (("x.json", "--mission", "m"), "not both"),
                                         (("--mission", "a/b"), "may only contain"),
                                         (("--mission", "m", "--port", "70000"), "--port must be in")])
def test_bad_input_is_one_line_and_exit_code_2(args, words, capsys, monkeypatch):
    monkeypatch.chdir(REPO)       # refused before a session or a server starts: run in this process
    assert main(["view", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "Traceback" not in err, err


def test_an_unreadable_result_is_refused_with_the_reason(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"schema": "other"}))
    assert main(["view", str(path)]) == 2
    assert "schema" in capsys.readouterr().err


def test_a_replay_serves_every_timestep_of_the_result(tmp_path):
    example = REPO / "examples" / "result-small.json"
    process = subprocess.Popen([*TSOTAN, "view", str(example), "--port", "0"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=REPO, env=python_env())
    try:
        url = re.search(r"(http://\S+)", wait_for_line(process.stdout, "tsotan view: http", 30)[-1]).group(1)
        state = _get(view_url(url, "api/state"))
        assert state["info"]["mode"] == "replay" and len(state["frames"]) == json.loads(example.read_text())["makespan"] + 1
    finally:
        process.terminate()
        process.communicate(timeout=10)
    assert process.returncode == 0   # SIGTERM is a clean stop


@pytest.mark.zenoh
@pytest.mark.timeout(60)
def test_the_viewer_connects_with_a_zenoh_config_file_of_its_own(hub, endpoint, keys, tmp_path):
    from tsotan_dist.protocol import MissionInfo
    from tsotan_dist.transport.mission_bus import CoordinatorBus

    bus = CoordinatorBus(hub, keys)
    bus.serve_mission_info(MissionInfo(keys.mission, ("..", ".."), 1.5, "tsotan", 10, 5))
    config = tmp_path / "viewer.json5"
    # What a read-only credential would come in: everything but mode and --connect is the file's.
    config.write_text('{ scouting: { multicast: { enabled: false } }, transport: { link: { tx: { lease: 1000 } } } }')
    process = subprocess.Popen([*TSOTAN, "view", "--mission", keys.mission, "--connect", endpoint, "--config",
                                str(config), "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               cwd=REPO, env=python_env())
    try:
        url = re.search(r"(http://\S+)", wait_for_line(process.stdout, "tsotan view: http", 30)[-1]).group(1)
        assert _get(view_url(url, "api/state"))["info"]["rows"] == ["..", ".."]
    finally:
        process.terminate()
        process.communicate(timeout=10)
        bus.close()
