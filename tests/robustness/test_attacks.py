"""Attacks from a plain Zenoh client on a launched mission's hub (the attack set: scripts/attacks.py): each
fails, the mission completes with every accepted task done and no robot lost."""

from __future__ import annotations

import contextlib
import json
import sys

import pytest
import zenoh

from tsotan_dist.keys import MissionKeys
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

from launching import REPO, client_file, finish, mission_processes, wait_for_line
from robustness_support import check_result, mission_toml, role_options

sys.path.insert(0, str(REPO / "scripts"))
from attacks import ADMITTED_ATTACKS, OPEN_HUB_ATTACKS, RACING_ATTACKS, Sniffer  # noqa: E402

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def attacker_options(out, who: str, *flags: str) -> SessionOptions:
    if who == "anyone":
        return SessionOptions()
    if who.startswith("robot-"):   # a robot's own credential, used by someone else
        return SessionOptions(credentials=str(out.with_name(f"{out.stem}.{who}.json")), user=who)   # its own file
    return SessionOptions(config_file=str(client_file(out, who)))


def run_attacked_mission(launcher, tmp_path, endpoint, mission, attacks, *flags, attackers=("anyone",),
                         taken_out=()):
    """Launch a mission, let each attacker (a role's credential, or ``anyone`` on an open hub) run every
    attack in turn, checking after each that the clock goes on and every robot still reports. The robots
    of `taken_out` are those a second stream of reports speaks for: each must be out, with an alert."""
    config = tmp_path / "mission.toml"
    # Late queued tasks keep the mission going while it is attacked.
    config.write_text(mission_toml(robots=3, initial=4, queued=3, probability=0.02, tick_s=0.05, seed=4))
    out = tmp_path / "result.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out), *flags,
                       stderr_to_file=True)
    wait_for_line(process.stdout, "robots are up")
    keys = MissionKeys(mission)
    with contextlib.ExitStack() as stack:
        sniffer = Sniffer(stack.enter_context(open_session(client_config([endpoint], role_options(out, "viewer", *flags)))),
                          keys)
        for who in attackers:
            session = stack.enter_context(open_session(client_config([endpoint], attacker_options(out, who, *flags))))
            for name, attack in attacks.items():
                t = attack(session, keys, sniffer)
                sniffer.wait_ticks(5)
                sniffer.wait_reports(t + 2, robots=3)
                assert process.poll() is None, f"the mission ended after the {name} attack by {who}"
    _, stderr = finish(process, 120)
    assert process.returncode == 0, stderr[-3000:]
    result = json.loads(out.read_text())
    assert result["completed"], result["stopped_reason"]
    assert all(r["failed_at"] is None for r in result["robots"] if r["id"] not in taken_out), "a robot was lost"
    out_now = {r["id"] for r in result["robots"] if r["failed_at"] is not None}
    alerted = {a["robot"] for a in result.get("alerts", []) if a["alert"] == "taken out"}
    assert out_now == alerted == set(taken_out), (out_now, result.get("alerts"))
    assert all(t["status"] == "completed" for t in result["tasks"])
    # Nobody waited out a step timeout: the mission never stalled for a robot two streams spoke for.
    assert "no report from" not in stderr
    assert all(b["omega"] <= b["assignment_makespan"] + 1e-9 for b in result["bounds"]), "a broken bound"
    check_result(result)
    assert mission_processes(mission) == []
    return result, stderr


def test_an_open_hub_still_stops_forged_clock_plan_control_and_state(launcher, tmp_path, endpoint, mission):
    # Anyone on an open hub may write r0's and r1's reports: two streams then report for them, so both are
    # taken out (safely: the mission goes on with r2).
    _, stderr = run_attacked_mission(launcher, tmp_path, endpoint, mission, OPEN_HUB_ATTACKS, "--insecure",
                                     taken_out=("r0", "r1"))
    assert "two sessions speak for this robot" in stderr


def test_a_default_mission_admits_no_stranger_and_stops_every_attack_from_admitted_clients(
        launcher, tmp_path, endpoint, mission):
    out = tmp_path / "result.json"
    result, stderr = run_attacked_mission(launcher, tmp_path, endpoint, mission, ADMITTED_ATTACKS,
                                          attackers=("submitter", "viewer", "robot-r1"), taken_out=("r1",))
    # robot-r1 may write r1's reports: its far reports race the real ones, so r1 is taken out.
    assert "two sessions speak for this robot" in stderr
    # Without a credential, or with a wrong one, nobody gets in at all.
    for options in (SessionOptions(connect_timeout_ms=500),
                    SessionOptions(connect_timeout_ms=500, config_file=str(client_file(out, "submitter")))):
        if options.config_file:
            tampered = tmp_path / "tampered.json5"
            tampered.write_text(client_file(out, "submitter").read_text().replace('"password": "', '"password": "x'))
            options = SessionOptions(config_file=str(tampered))
        with pytest.raises(zenoh.ZError):
            with open_session(client_config([endpoint], options)):
                pass


def test_racing_reports_with_a_stolen_robot_secret_take_that_robot_out_safely(launcher, tmp_path, endpoint,
                                                                            mission):
    result, stderr = run_attacked_mission(launcher, tmp_path, endpoint, mission, RACING_ATTACKS,
                                          attackers=("robot-r1",), taken_out=("r1",))
    [alert] = [a for a in result["alerts"] if a["robot"] == "r1"]
    assert "two reports for t=" in alert["reason"]
    assert any(e["type"] == "alert" and e["robot"] == "r1" for e in result["events"])
