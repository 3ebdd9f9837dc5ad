"""`tsotan launch --robots-per-process K`: robot agents K to a process, each still its own agent."""

import json

import pytest

from tsotan_dist.cli import main
from tsotan_dist.config import load_config
from tsotan_dist.runner import mission_result, without_timings
from tsotan_dist.simulator import simulate

from launching import mission_processes, mission_toml

pytestmark = pytest.mark.zenoh


def comparable(result):
    return {k: v for k, v in without_timings(result).items() if k not in {"transport", "mission"}}


def test_robots_hosted_two_to_a_process_give_the_simulators_result(launcher, endpoint, mission, tmp_path):
    config = tmp_path / "hosted.toml"
    config.write_text(mission_toml(robots=4, initial=4, queued=2, probability=0.3, tick_s=0.0, size=10))
    out = tmp_path / "hosted.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       "--robots-per-process", "2")
    stdout, stderr = process.communicate(timeout=180)
    assert process.returncode == 0, stderr
    launched = json.loads(out.read_text())
    assert launched["completed"] and launched["incidents"]["count"] == 0
    assert comparable(launched) == comparable(mission_result(simulate(load_config(config))))
    # The agents start once the hub listens: none of them knocked on a hub that was not there.
    assert "cannot reach the hub" not in stderr, stderr
    assert mission_processes(mission) == []


def test_faults_are_refused_with_hosted_robots(tmp_path, capsys):
    config = tmp_path / "faulty.toml"
    config.write_text(mission_toml(robots=2, initial=2, queued=0))
    # Refused before anything starts: in this process, no hub, no agent.
    assert main(["launch", str(config), "--out", str(tmp_path / "x.json"), "--robots-per-process", "2",
                 "--kill", "r0@3"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "tsotan launch: error: faults signal a robot's process: with --robots-per-process 2 each would hit "
        "every robot of its process; use 1"]
