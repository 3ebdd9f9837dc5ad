"""Robots killed (SIGKILL) or hung (SIGSTOP) mid-mission by `tsotan launch --kill/--hang/--cont` and [[faults]]."""

import json
import socket
import time

import numpy as np
import pytest

from tsotan_dist.cli import main
from tsotan_dist.protocol import MissionStatus
from tsotan_dist.transport.load import submit_concurrently
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

from launching import client_file, finish, mission_processes, wait_for_line
from robustness_support import check_result, mission_toml

pytestmark = pytest.mark.zenoh


def launch(launcher, tmp_path, endpoint, mission, config: str, *extra: str, timeout: float = 60.0):
    path = tmp_path / "mission.toml"
    path.write_text(config)
    out = tmp_path / "result.json"
    process = launcher("launch", str(path), "--listen", endpoint, "--mission", mission, "--out", str(out), *extra,
                       stderr_to_file=True)
    stdout, stderr = finish(process, timeout)
    return process.returncode, json.loads(out.read_text()) if out.is_file() else None, stderr


def random_faults(seed: int, robots: int, count: int) -> list[tuple[str, int, str]]:
    rng = np.random.default_rng(seed)
    chosen = rng.choice(robots, size=count, replace=False)
    return [(f"r{robot}", int(rng.integers(2, 25)), str(rng.choice(["kill", "hang"]))) for robot in chosen]


@pytest.mark.parametrize("seed", [11, 12])
def test_random_kills_and_hangs_lose_no_task(launcher, tmp_path, endpoint, mission, seed):
    faults = random_faults(seed, robots=4, count=2)
    # One fault from the config's [[faults]], one from the command line.
    config = mission_toml(robots=4, tick_s=0.05, seed=seed, faults=faults[:1])
    robot, t, kind = faults[1]
    code, result, stderr = launch(launcher, tmp_path, endpoint, mission, config, f"--{kind}", f"{robot}@{t}")
    assert code == 0, stderr
    assert result["completed"], result["stopped_reason"]
    injected = {(f["robot"], f["kind"], f["t"]) for f in result["faults"]}
    assert injected == {(r, k, t) for r, t, k in faults}
    failed = {r["id"]: r["failed_at"] for r in result["robots"] if r["failed_at"] is not None}
    assert failed.keys() == {r for r, _, _ in faults}
    for fault in result["faults"]:
        # The failure is decided at the injected timestep or within a few after (tick_s = 0.05).
        assert fault["injected_at"] == fault["t"]     # the launcher hears every tick
        assert fault["injected_at"] <= failed[fault["robot"]] <= fault["injected_at"] + 3, (fault, failed)
    check_result(result)
    assert mission_processes(mission) == []


def test_hung_robot_rejoins_after_sigcont_and_gets_plans_again(launcher, tmp_path, endpoint, mission):
    # Two robots: r0 dies, r1 hangs; while r1 is hung nobody can work, so every task done after it
    # is back was done by the rejoined r1, following the plans it got again.
    config = mission_toml(robots=2, initial=3, queued=4, probability=0.3, tick_s=0.05, seed=5)
    code, result, stderr = launch(launcher, tmp_path, endpoint, mission, config,
                                  "--kill", "r0@2", "--hang", "r1@6", "--cont", "r1@30")
    assert code == 0, stderr
    assert result["completed"], result["stopped_reason"]
    events = [e for e in result["events"] if e.get("robot") == "r1" and e["type"] in ("robot_failed", "robot_rejoined")]
    assert [e["type"] for e in events] == ["robot_failed", "robot_rejoined"]
    failed_t, back_t = events[0]["t"], events[1]["t"]
    assert back_t > 30 > failed_t
    robots = {r["id"]: r for r in result["robots"]}
    assert robots["r1"]["failed_at"] is None and robots["r0"]["failed_at"] is not None
    # It rejoins where it stopped, or one move on: a tick that reached it just before SIGSTOP is handled
    # (along its old plan) right after SIGCONT, before it learns it missed the ticks after it.
    (x0, y0), (x1, y1) = events[0]["cell"], events[1]["cell"]
    assert abs(x0 - x1) + abs(y0 - y1) <= 1
    later = [t for t in result["tasks"] if t["status"] == "completed" and t["completed_at"] > back_t]
    assert later and all(t["completed_by"] == "r1" for t in later)
    assert len(set(map(tuple, robots["r1"]["path"][back_t:]))) > 1     # it moved again
    check_result(result)
    assert mission_processes(mission) == []


def launch_refused(capsys, tmp_path, *argv: str) -> str:
    """`tsotan launch ...` run in this process (these inputs are refused before a hub or robot starts, so a
    subprocess would only add its start-up): exit 2, nothing written; its one stderr line."""
    assert main(["launch", *argv, "--out", str(tmp_path / "never" / "r.json")]) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err + captured.out and not (tmp_path / "never").exists()
    assert len(captured.err.strip().splitlines()) == 1, captured.err
    return captured.err


@pytest.mark.parametrize("flags, words", [
    (["--kill", "r9@3"], "unknown robot 'r9'"),
    (["--hang", "r1"], "expected ROBOT@T"),
    (["--kill", "r1@-2"], "expected ROBOT@T"),
    (["--cont", "r1@5"], "not hung"),
    (["--kill", "r1@5", "--hang", "r1@9"], "already killed"),
])
def test_bad_fault_specs_are_one_line_errors(capsys, tmp_path, endpoint, mission, flags, words):
    path = tmp_path / "mission.toml"
    path.write_text(mission_toml(robots=2))
    stderr = launch_refused(capsys, tmp_path, str(path), "--listen", endpoint, "--mission", mission, *flags)
    assert words in stderr, stderr


def test_unknown_robot_in_config_faults_is_a_one_line_error(capsys, tmp_path, endpoint, mission):
    path = tmp_path / "mission.toml"
    path.write_text(mission_toml(robots=2, faults=[("r7", 4, "kill")]))
    assert "r7" in launch_refused(capsys, tmp_path, str(path), "--listen", endpoint, "--mission", mission)


def test_with_every_robot_failed_the_mission_says_so_refuses_tasks_and_ends_after_the_grace(
        launcher, tmp_path, endpoint, mission):
    grace = 3
    config = mission_toml(robots=2, initial=4, queued=8, probability=0.05, tick_s=0.05,
                          faults=[("r0", 3, "kill"), ("r1", 4, "kill")])
    path = tmp_path / "mission.toml"
    path.write_text(config.replace("[tsotan]", f"no_robot_grace_s = {grace}\n[tsotan]"))
    out = tmp_path / "result.json"
    process = launcher("launch", str(path), "--listen", endpoint, "--mission", mission, "--out", str(out),
                       stderr_to_file=True)
    wait_for_line(process.stdout, "robots are up")
    notices = []
    with open_session(client_config([endpoint], SessionOptions(config_file=str(client_file(out, "viewer"))))) \
            as session:
        session.declare_subscriber(f"tsotan/{mission}/status", lambda s: notices.append(
            (time.monotonic(), MissionStatus.decode(s.payload.to_bytes()))))
        deadline = time.monotonic() + 30
        while not any(status.notice for _, status in notices):
            assert time.monotonic() < deadline and process.poll() is None, "no status said that no robot is alive"
            time.sleep(0.02)
        said_at, status = next((at, s) for at, s in notices if s.notice)
        assert status.robots_alive == 0 and "no robot alive" in status.notice
        [late] = submit_concurrently(endpoint, mission, [(0, 0)], submitters=1, id_prefix="late",
                                     config_file=str(client_file(out, "submitter")))
    assert late.reply is not None and not late.reply.accepted and late.reply.reason == "no robot alive"
    _, stderr = finish(process, 60)
    ended_after = time.monotonic() - said_at
    assert process.returncode == 1, stderr[-2000:]
    result = json.loads(out.read_text())
    assert not result["completed"] and "no robot alive" in result["stopped_reason"]
    # Not before the grace (a machine's load can only make it later; finish() bounds how much later).
    assert grace - 0.5 <= ended_after, ended_after
    print(f"every robot failed: the mission ended {ended_after:.2f} s after the status said so (grace {grace} s)")
    assert mission_processes(mission) == []


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_an_unusable_endpoint_is_a_one_line_error(capsys, mission, tmp_path):
    config = tmp_path / "mission.toml"
    config.write_text(mission_toml(robots=2))
    assert "99999" in launch_refused(capsys, tmp_path, str(config), "--listen", "tcp/127.0.0.1:99999", "--mission", mission)
    assert mission_processes(mission) == []


@pytest.mark.parametrize("same_name", [True, False])
def test_a_second_mission_on_a_taken_port_leaves_the_first_alone(launcher, mission, tmp_path, same_name):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    config = tmp_path / "mission.toml"
    config.write_text(mission_toml(robots=3, initial=4, queued=2, probability=0.2, tick_s=0.8))
    out = tmp_path / "first.json"
    first = launcher("launch", str(config), "--listen", endpoint, "--mission", mission,
                     "--out", str(out))
    wait_for_line(first.stdout, "robots are up")
    second = launcher("launch", str(config), "--listen", endpoint, "--mission",
                      mission if same_name else f"{mission}-b", "--out", str(tmp_path / "second.json"))
    _, stderr = second.communicate(timeout=60)
    assert second.returncode == 2, (first.poll(), stderr)
    assert len(stderr.strip().splitlines()) == 1 and "already in use" in stderr, stderr
    assert first.poll() is None, "the first mission was over before the second was tried"
    first.communicate(timeout=120)
    result = json.loads(out.read_text())
    assert first.returncode == 0 and result["completed"]
    assert all(r["failed_at"] is None for r in result["robots"])
    check_result(result)
    assert mission_processes(mission) == []
