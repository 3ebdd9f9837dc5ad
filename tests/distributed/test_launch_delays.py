"""`tsotan launch` with delayed robots: the agents' drivers draw the simulator's delays, and the
coordinator releases the same moves, so a lockstep launch gives the simulator's result exactly."""

import json

import pytest

from tsotan_dist.config import load_config
from tsotan_dist.result_validation import executed_path_violations
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate

from launching import mission_processes
from test_launch import comparable

pytestmark = pytest.mark.zenoh

DELAYS = """
[execution]
driver = "delayed"
delay_probability = 0.2
delay_ticks = [1, 3]
"""


def test_a_delayed_launch_gives_the_delayed_simulation_s_result(launcher, endpoint, mission, small_config, tmp_path):
    config = small_config()
    config.write_text(config.read_text().replace('robots]\ncount = 3', 'robots]\ncount = 5') + DELAYS)
    out = tmp_path / "launched.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out))
    stdout, stderr = process.communicate(timeout=180)
    assert process.returncode == 0, stderr
    launched = json.loads(out.read_text())
    simulated = mission_result(simulate(load_config(config)))
    assert sum(simulated["execution"]["delay_ticks"].values()) > 0      # the robots were late
    assert launched["completed"] and comparable(launched) == comparable(simulated)
    assert executed_path_violations(launched) == []
    assert mission_processes(mission) == []
