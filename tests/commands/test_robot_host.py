"""`tsotan robot-host`: its agents' argument lists are checked as `tsotan agent` checks them, one line each."""

import json

import pytest

from tsotan_dist.cli import main


def agent_args(robot_id: str, mission: str = "m") -> list[str]:
    return ["--mission", mission, "--id", robot_id, "--generator", "random", "--width", "8", "--height", "8",
            "--density", "0", "--start", "0", "0", "--connect", "tcp/127.0.0.1:1"]


@pytest.mark.parametrize("content, words", [
    ("not json", 'expected JSON {"agents": [[tsotan agent arguments], ...]}'),
    (json.dumps({"agents": []}), '"agents" must be a non-empty list of lists of strings'),
    (json.dumps({"agents": [agent_args("r0"), agent_args("r0")]}), "a robot id appears twice"),
    (json.dumps({"agents": [agent_args("r0"), agent_args("r1", "other")]}),
     "an agent serves another mission than --mission m"),
    (json.dumps({"agents": [agent_args("r0"), [*agent_args("r1"), "--team-index", "3"]]}),
     "agent 1: --team-index 3 is outside a team of --team-size 1"),
])
def test_a_bad_host_file_is_one_line(tmp_path, capsys, content, words):
    path = tmp_path / "host.json"
    path.write_text(content)
    assert main(["robot-host", str(path), "--mission", "m"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"tsotan robot-host: error: {path}: ") and words in lines[0], lines
