"""A robot host (`tsotan robot-host`, `agents.host`): its agents come up as separate robots, a SIGTERM ends them all."""

import json
import signal
import sys

import pytest

from agents.robot import agent_command
from tsotan_dist.graphs import RobotSpec
from tsotan_dist.transport.liveliness import Presence

pytestmark = pytest.mark.zenoh


def test_a_host_runs_each_robot_as_its_own_agent_and_a_sigterm_ends_them_all(hub, endpoint, keys, tiny_map,
                                                                                processes, tmp_path):
    presence = Presence(hub, keys)
    try:
        lists = [agent_command(keys.mission, RobotSpec(robot_id, start), [endpoint], map_file=str(tiny_map))[3:]
                 for robot_id, start in (("r0", (0, 0)), ("r1", (1, 0)), ("r2", (2, 0)))]
        listing = tmp_path / "host.json"
        listing.write_text(json.dumps({"agents": lists}))
        host = processes.start([sys.executable, "-m", "tsotan_dist", "robot-host", str(listing),
                                "--mission", keys.mission])
        assert presence.wait_for(["r0", "r1", "r2"], timeout=60), presence.alive   # one token per robot
        host.send_signal(signal.SIGTERM)
        assert host.wait(timeout=30) == 0
        assert presence.wait_gone("r0", 10) and presence.wait_gone("r1", 10) and presence.wait_gone("r2", 10)
    finally:
        presence.close()
