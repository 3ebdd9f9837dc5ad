"""A deployment from the documented commands: `tsotan credentials --tls`, the coordinator on the folder,
every robot from the line `--show-agents` prints for it (its own credential file), a task generator with
the submitter's file. Over TLS with the mission's access rules, on loopback."""

from __future__ import annotations

import json
import shlex
import socket
import subprocess
import sys

import pytest

from launching import REPO, python_env, wait_for_line
from robustness_support import mission_toml


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def tsotan(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tsotan_dist", *args], cwd=REPO, env=python_env(),
                          capture_output=True, text=True, timeout=120)


@pytest.mark.zenoh
def test_a_tls_deployment_from_the_documented_commands(launcher, mission, tmp_path):
    config = tmp_path / "mission.toml"
    config.write_text(mission_toml(robots=2, initial=3, queued=3, probability=0.1, tick_s=0.1))
    creds = tmp_path / "creds"
    hub = f"tls/127.0.0.1:{free_port()}"
    made = tsotan("credentials", str(config), "--hub", hub, "--out", str(creds), "--mission", mission, "--tls")
    assert made.returncode == 0, made.stderr
    shown = tsotan("coordinator", str(config), "--mission", mission, "--credentials", str(creds), "--show-agents")
    assert shown.returncode == 0, shown.stderr
    agent_lines = shown.stdout.strip().splitlines()
    out = tmp_path / "result.json"
    coordinator = launcher("coordinator", str(config), "--mission", mission, "--credentials", str(creds),
                           "--out", str(out), "--no-journal", "--agent-wait", "60")
    assert hub in "".join(wait_for_line(coordinator.stdout, "waiting for"))
    for line in agent_lines:
        words = shlex.split(line)
        assert words[:2] == ["tsotan", "agent"] and f"--connect {hub}" in line
        launcher(*words[1:], stderr_to_file=True)
    wait_for_line(coordinator.stdout, "robots are up")
    submitted = tsotan("submit", "--mission", mission, "--config", str(creds / "submitter.json5"), "1", "1",
                       "--id", "outside")
    # (1, 1) may be an obstacle on this map: either answer is an answer from the coordinator, over TLS.
    assert submitted.returncode in (0, 1), submitted.stderr
    reply = json.loads(submitted.stdout)
    # A robot's credential may not submit: the hub drops its query (its own line says so).
    as_robot = tsotan("submit", "--mission", mission, "--config", str(creds / "viewer.json5"), "1", "1")
    assert as_robot.returncode == 2 and len(as_robot.stderr.strip().splitlines()) == 1
    stdout, stderr = coordinator.communicate(timeout=120)
    assert coordinator.returncode == 0, stderr
    result = json.loads(out.read_text())
    assert result["completed"]
    if reply["status"] == "accepted":
        assert next(t for t in result["tasks"] if t["id"] == "outside")["status"] == "completed"


@pytest.mark.zenoh
def test_ctrl_c_stops_a_coordinator_waiting_for_robots(launcher, mission, endpoint, tmp_path):
    import signal

    coordinator = launcher("coordinator", "--mission", mission, "--listen", endpoint, "--insecure", "--no-journal",
                           "--agent-wait", "3600")
    wait_for_line(coordinator.stdout, "waiting for")
    coordinator.send_signal(signal.SIGINT)
    stdout, stderr = coordinator.communicate(timeout=30)    # a guard against a hang: it used to wait out --agent-wait
    lines = [line for line in stderr.strip().splitlines() if "warning: --insecure" not in line]
    # The mission did not start: its (empty) result is the answer, no error line and no traceback.
    assert coordinator.returncode == 1 and lines == [], stderr
    assert "interrupted by SIGINT (Ctrl-C) before the mission started" in stdout
