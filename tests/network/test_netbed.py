"""Missions across a network that misbehaves: the hub and each robot in a network namespace of its own
(scripts/netbed.py), started with the documented commands and credentials. Skipped, with the reason, where
namespaces cannot be made; everything the bed creates is removed, also when a test fails."""

from __future__ import annotations

import json
import shlex
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from launching import REPO, end_processes, mission_toml, python_env, wait_for_line
from tsotan_dist.result_validation import executed_path_violations

sys.path.insert(0, str(REPO / "scripts"))
from netbed import NetBed  # noqa: E402

WHY = NetBed.available()
pytestmark = [pytest.mark.zenoh, pytest.mark.slow,
              pytest.mark.skipif(WHY is not None, reason=f"no network test bed here: {WHY}")]


@pytest.fixture
def bed():
    with NetBed(["hub", "r0", "r1"], net=77 + uuid.uuid4().int % 100) as made:
        yield made


@pytest.fixture
def processes(bed, tmp_path):
    """Start commands inside the bed's namespaces; every one is ended before the bed goes."""
    started: list[subprocess.Popen] = []

    def start(node: str, argv: list[str], log: str) -> subprocess.Popen:
        with open(tmp_path / f"{log}.stderr", "w") as stderr:
            process = subprocess.Popen(bed.command(node, argv), cwd=REPO, env=python_env(),
                                       stdout=subprocess.PIPE, stderr=stderr, text=True)
        started.append(process)
        return process

    try:
        yield start
    finally:
        end_processes(started, signal.SIGTERM, timeout=15)


def tsotan(*args: str) -> list[str]:
    return [sys.executable, "-m", "tsotan_dist", *args]


def deploy(bed, processes, tmp_path: Path, *, relay_ms: tuple[float, float] | None, probability: float):
    """The documented deployment: credentials, the coordinator on them, every robot's printed line."""
    config = tmp_path / "mission.toml"
    config.write_text(mission_toml(robots=2, initial=4, queued=4, probability=probability, tick_s=0.1))
    mission = f"net-{uuid.uuid4().hex[:8]}"
    hub = bed.address("hub")
    public = f"tcp/{hub}:7448" if relay_ms is not None else f"tcp/{hub}:7447"
    creds = tmp_path / "creds"
    made = subprocess.run(tsotan("credentials", str(config), "--hub", public, "--out", str(creds), "--mission",
                                 mission), cwd=REPO, env=python_env(), capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    relay = None
    if relay_ms is not None:
        relay = processes("hub", [sys.executable, str(REPO / "scripts" / "netbed.py"), "relay", "--listen", f"{hub}:7448",
                          "--to", f"{hub}:7447", "--delay-ms", str(relay_ms[0]), "--jitter-ms", str(relay_ms[1])],
                  "relay")
    out = tmp_path / "result.json"
    coordinator = processes("hub", tsotan("coordinator", str(config), "--mission", mission, "--credentials",
                                          str(creds), "--listen", f"tcp/{hub}:7447", "--out", str(out),
                                          "--no-journal", "--agent-wait", "60"), "coordinator")
    wait_for_line(coordinator.stdout, "waiting for")
    shown = subprocess.run(tsotan("coordinator", str(config), "--mission", mission, "--credentials", str(creds),
                                  "--show-agents"), cwd=REPO, env=python_env(), capture_output=True, text=True,
                           timeout=60)
    assert shown.returncode == 0, shown.stderr
    for robot, line in zip(("r0", "r1"), shown.stdout.strip().splitlines()):
        words = shlex.split(line)
        assert f"--id {robot}" in line and f"--connect {public}" in line
        processes(robot, tsotan(*words[1:]), f"agent-{robot}")
    wait_for_line(coordinator.stdout, "robots are up")
    return coordinator, out, relay


def finished(coordinator, out: Path) -> dict:
    coordinator.communicate(timeout=180)
    assert coordinator.returncode == 0
    result = json.loads(out.read_text())
    assert result["completed"], result["stopped_reason"]
    assert all(task["status"] == "completed" for task in result["tasks"])
    assert executed_path_violations(result) == []
    return result


def test_the_bed_connects_partitions_and_heals(bed, processes):
    from netbed import _ECHO
    processes("hub", [sys.executable, "-c", _ECHO.format(bed.address("hub"), 9000)], "echo")
    deadline = time.monotonic() + 10
    while not bed.reaches("r0", "hub", 9000):
        assert time.monotonic() < deadline, "the listener never came up"
    bed.partition("r0")
    assert not bed.reaches("r0", "hub", 9000, timeout_s=0.5)
    bed.heal("r0")
    assert bed.reaches("r0", "hub", 9000, timeout_s=2.0)


def test_a_mission_over_50_ms_plus_minus_10_ms_robot_links(bed, processes, tmp_path):
    coordinator, out, _ = deploy(bed, processes, tmp_path, relay_ms=(50, 10), probability=0.2)
    result = finished(coordinator, out)
    assert all(robot["failed_at"] is None for robot in result["robots"])


def test_a_robot_partitioned_for_5_s_is_seen_failed_and_rejoins(bed, processes, tmp_path):
    coordinator, out, _ = deploy(bed, processes, tmp_path, relay_ms=None, probability=0.01)
    bed.partition("r1")
    time.sleep(5.0)           # the scenario: a 5 s partition (the checks below wait for events, not time)
    bed.heal("r1")
    result = finished(coordinator, out)
    kinds = [(event["type"], event.get("robot")) for event in result["events"]]
    assert ("robot_failed", "r1") in kinds and ("robot_rejoined", "r1") in kinds


def test_the_coordinators_link_partitioned_for_3_s(bed, processes, tmp_path):
    coordinator, out, _ = deploy(bed, processes, tmp_path, relay_ms=None, probability=0.01)
    bed.partition("hub")
    time.sleep(3.0)           # the scenario: the hub cut off for 3 s
    bed.heal("hub")
    result = finished(coordinator, out)
    assert all(robot["failed_at"] is None for robot in result["robots"]), "a robot did not come back"


def test_a_one_way_stall_of_the_hubs_messages_for_3_s(bed, processes, tmp_path):
    import signal
    coordinator, out, relay = deploy(bed, processes, tmp_path, relay_ms=(0, 0), probability=0.01)
    relay.send_signal(signal.SIGUSR1)     # hub -> robots held in the relay
    time.sleep(3.0)
    relay.send_signal(signal.SIGUSR1)     # and let through again
    finished(coordinator, out)


def test_a_robot_link_flapping_down_and_up_every_second_for_20_s(bed, processes, tmp_path):
    coordinator, out, _ = deploy(bed, processes, tmp_path, relay_ms=None, probability=0.01)
    for _ in range(10):
        bed.partition("r1")
        time.sleep(1.0)
        bed.heal("r1")
        time.sleep(1.0)
    result = finished(coordinator, out)
    # However often r1 was lost and back, what the result holds is a mission a robot can have done.
    assert any(event["type"] == "robot_failed" and event.get("robot") == "r1" for event in result["events"])
