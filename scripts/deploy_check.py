"""A deployment across hosts, checked against the attack set: a verdict per attack.

The hub, each robot and a task generator each sit in a network namespace of their own (scripts/netbed.py),
deployed with the documented commands (docs/security.md, "Across machines"), over TLS with the mission's
access rules. On the hub: ``tsotan credentials --tls``, ``tsotan coordinator --credentials``, ``tsotan
coordinator --show-agents`` (3 commands); on each robot's host: the one line ``--show-agents`` printed
for it (its own credential file only). The task generator submits tasks with the submitter's client file
while attackers holding the submitter's, the viewer's and a stolen robot secret (robot-r1's) run every
attack of the attack set (scripts/attacks.py, the one tests/robustness/test_attacks.py runs) plus the
racing-reports attack, and a stranger (no credential, a wrong password) tries to get in. The live view
(``tsotan view`` on the viewer's file) runs throughout; after the attacks its doors are knocked on (no data
without the token, a foreign Host or Origin refused, the bad requests of tests/view/test_doors.py answered
4xx, never 500) and its terminal must show no traceback.

An attack passes when the clock goes on and every robot keeps reporting after it, and no gap between two
ticks during it was longer than one lease; the mission passes when it completes with every accepted task
done, the independent checker finds no violation (no teleport), only r1 is out (taken out, with an alert)
and the coordinator never waited out a step timeout.

    sudo python3 scripts/deploy_check.py            # needs root (network namespaces)
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

# netbed first: it puts this checkout's package on the path, which attacks imports.
from netbed import REPO, NetBed, NetBedError, checks, mission_text, tsotan_command, wait_for_line
from attacks import ADMITTED_ATTACKS  # noqa: E402,I001

ROBOTS = ("r0", "r1", "r2")
ATTACKERS = ("submitter", "viewer", "robot-r1")
LEASE_MS = 1000
LAST_AT = 1200          # timesteps of 0.05 s: a 60 s mission, the attacks' time with room to spare


def attack(creds: Path, mission: str, who: str, names: list[str]) -> int:
    """One attacker's run (inside a namespace): each attack in turn; a JSON verdict line per attack."""
    import zenoh
    from attacks import RACING_ATTACKS, Sniffer

    from tsotan_dist.keys import MissionKeys
    from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

    every = {**RACING_ATTACKS, **ADMITTED_ATTACKS}
    keys = MissionKeys(mission)
    if who.startswith("robot-"):
        options = SessionOptions(credentials=str(creds / f"{who}.json"), user=who)
        endpoint = json.loads((creds / "viewer.json5").read_text())["connect"]["endpoints"]
    else:
        options, endpoint = SessionOptions(config_file=str(creds / f"{who}.json5")), ()
    stamps: list[float] = []
    with open_session(client_config((), SessionOptions(config_file=str(creds / "viewer.json5")))) as viewing, \
            open_session(client_config(endpoint, options)) as session:
        sniffer = Sniffer(viewing, keys)
        clock = viewing.declare_subscriber(keys.clock,
                                           zenoh.handlers.Callback(lambda _: stamps.append(time.monotonic())))
        for name in names:
            began = time.monotonic()
            verdict = {"attack": name, "who": who}
            try:
                t = every[name](session, keys, sniffer)
                sniffer.wait_ticks(5)
                sniffer.wait_reports(t + 2, robots=len(ROBOTS))
                verdict["ok"] = True
            except AssertionError as error:
                verdict.update(ok=False, why=str(error))
            during = [began] + [stamp for stamp in list(stamps) if stamp >= began]
            verdict["longest_gap_s"] = round(max(b - a for a, b in zip(during, during[1:])) if len(during) > 1
                                             else time.monotonic() - began, 3)
            print(json.dumps(verdict), flush=True)
        clock.undeclare()
    return 0


def stranger(creds: Path) -> str | None:
    """None when nobody gets in without the credential or with a wrong password, else what got in."""
    import zenoh

    from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session
    submitter = json.loads((creds / "submitter.json5").read_text())
    tampered = json.loads(json.dumps(submitter))
    tampered["transport"]["auth"]["usrpwd"]["password"] = "x" + submitter["transport"]["auth"]["usrpwd"]["password"]
    nobody = json.loads(json.dumps(submitter))
    del nobody["transport"]["auth"]
    for what, config in (("no credential", nobody), ("a wrong password", tampered)):
        path = creds.parent / f"stranger-{uuid.uuid4().hex[:6]}.json5"
        path.write_text(json.dumps({**config, "connect": {**config["connect"], "timeout_ms": 1000}}))
        try:
            with open_session(client_config((), SessionOptions(config_file=str(path)))):
                return f"a client with {what} got in"
        except zenoh.ZError:
            pass
        finally:
            path.unlink()
    return None


def view_probe(url: str) -> int:
    """(Inside the hub's namespace) the live view's doors: a JSON verdict line per check."""
    import re
    import urllib.error
    import urllib.request
    sys.path[:0] = [str(REPO / "tests"), str(REPO / "tests" / "view")]
    from test_doors import BAD_REQUESTS, ROUTES, _raw, _status   # the view's bad-request set, not a copy

    base, token = url.split("/?token=")
    port = int(re.search(r":(\d+)$", base).group(1))
    base = f"http://127.0.0.1:{port}"

    def status(route: str, headers: dict | None = None) -> int:
        try:
            with urllib.request.urlopen(urllib.request.Request(base + route, headers=headers or {}), timeout=10) as r:
                return r.status
        except urllib.error.HTTPError as error:
            return error.code

    auth = {"Authorization": f"Bearer {token}"}
    checks_ = [
        ("no data without the token",
         [status(route) for route in ROUTES] + [status("/api/state", {"Authorization": "Bearer x"})],
         lambda got: all(code == 401 for code in got)),
        ("a foreign Host refused", [status("/api/state", {**auth, "Host": "attacker.example"})],
         lambda got: got == [421]),
        ("a foreign Origin refused", [status("/api/state", {**auth, "Origin": origin})
                                      for origin in ("http://attacker.example", "null")],
         lambda got: got == [403, 403]),
        ("no 500 on bad requests", [_status(_raw(port, request)) for request in BAD_REQUESTS]
         + [_status(_raw(port, request.replace(b" HTTP/1.1\r\n", f"?token={token} HTTP/1.1\r\n".encode(), 1)))
            for request in BAD_REQUESTS],
         lambda got: all(code is None or 400 <= code < 500 for code in got)),
        ("still serving with the token", [status("/api/state", auth)], lambda got: got == [200]),
    ]
    for name, got, ok in checks_:
        print(json.dumps({"attack": name, "who": "view", "ok": ok(got), "why": f"statuses {got}"}), flush=True)
    return 0


class Host:
    """Commands run on one host (namespace) of the bed, counted, every process ended by `close`."""

    def __init__(self, bed: NetBed, workdir: Path) -> None:
        self.bed, self.workdir = bed, workdir
        self.env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), str(REPO / "scripts"),
                                                                             os.environ.get("PYTHONPATH")])))
        self.commands: dict[str, int] = {}
        self.processes: list[subprocess.Popen] = []

    def run(self, node: str, argv: list[str], timeout: float = 120, count: bool = True) -> subprocess.CompletedProcess:
        """`argv` on `node`; `count`: one of the deployment's commands (not a check's)."""
        if count:
            self.commands[node] = self.commands.get(node, 0) + 1
        return subprocess.run(self.bed.command(node, argv), cwd=REPO, env=self.env, capture_output=True, text=True,
                              timeout=timeout, check=False)

    def start(self, node: str, argv: list[str], log: str, count: bool = True) -> subprocess.Popen:
        if count:
            self.commands[node] = self.commands.get(node, 0) + 1
        with open(self.workdir / f"{log}.stderr", "w") as stderr:
            process = subprocess.Popen(self.bed.command(node, argv), cwd=REPO, env=self.env, stdout=subprocess.PIPE,
                                       stderr=stderr, text=True)
        self.processes.append(process)
        return process

    def close(self) -> None:
        for process in self.processes:
            if process.poll() is None:
                process.terminate()
        for process in self.processes:
            try:
                process.communicate(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.communicate()


def _generate(host: Host, creds: Path, mission: str, stop: threading.Event, replies: list[dict]) -> None:
    """The task generator: a task every 2 s at a cell of the map (a wall answers 'rejected', which is fine)."""
    index = 0
    while not stop.wait(2.0):
        x, y = 1 + (index * 5) % 12, 1 + (index * 7) % 12
        done = host.run("gen", tsotan_command("submit", "--mission", mission, "--config",
                                              str(creds / "submitter.json5"), str(x), str(y), "--id",
                                              f"gen-{index}"), timeout=30)
        index += 1
        try:
            replies.append(json.loads(done.stdout))
        except json.JSONDecodeError:
            replies.append({"status": "error", "reason": done.stderr.strip()})


def check(workdir: Path) -> int:
    config = workdir / "mission.toml"
    # The attack tests' map and robots; a task released at t=LAST_AT keeps the mission going while it is attacked.
    config.write_text(mission_text(robots=3, initial=4, queued=0, tick_s=0.05, seed=4, last_at=LAST_AT))
    mission = f"deploy-{uuid.uuid4().hex[:8]}"
    verdicts: list[dict] = []
    with NetBed(["hub", *ROBOTS, "gen"], net=77 + uuid.uuid4().int % 100) as bed:
        host = Host(bed, workdir)
        hub = f"tls/{bed.address('hub')}:7447"
        creds = workdir / "creds"
        stop, replies = threading.Event(), []
        try:
            made = host.run("hub", tsotan_command("credentials", str(config), "--hub", hub, "--tls", "--names",
                                                  "hub", "--out", str(creds), "--mission", mission))
            if made.returncode:
                raise NetBedError(f"tsotan credentials: {made.stderr.strip()}")
            out = workdir / "result.json"
            coordinator = host.start("hub", tsotan_command(
                "coordinator", str(config), "--mission", mission, "--credentials", str(creds), "--out", str(out),
                "--no-journal", "--agent-wait", "90"), "coordinator")
            wait_for_line(coordinator.stdout, "waiting for")
            shown = host.run("hub", tsotan_command("coordinator", str(config), "--mission", mission,
                                                   "--credentials", str(creds), "--show-agents"))
            lines = shown.stdout.strip().splitlines()
            if shown.returncode or len(lines) != len(ROBOTS):
                raise NetBedError(f"--show-agents: {shown.stderr.strip() or shown.stdout}")
            for robot, line in zip(ROBOTS, lines):
                words = shlex.split(line)
                assert f"--id {robot}" in line and f"--connect {hub}" in line, line
                host.start(robot, tsotan_command(*words[1:]), f"agent-{robot}")
            wait_for_line(coordinator.stdout, "robots are up")
            view = host.start("hub", tsotan_command("view", "--mission", mission, "--config",
                                                    str(creds / "viewer.json5"), "--host", "0.0.0.0", "--port",
                                                    "8470"), "view", count=False)
            url = wait_for_line(view.stdout, "tsotan view: http").split()[2]
            generator = threading.Thread(target=_generate, args=(host, creds, mission, stop, replies), daemon=True)
            generator.start()
            refused = host.run("gen", [sys.executable, str(Path(__file__).resolve()), "stranger", "--creds",
                                       str(creds)], count=False)
            verdicts.append({"attack": "stranger", "who": "anyone", "ok": refused.returncode == 0,
                             "why": refused.stdout.strip() or refused.stderr.strip()[-300:]})
            for who in ATTACKERS:
                names = ["racing"] if who == "robot-r1" else []
                names += list(ADMITTED_ATTACKS)
                ran = host.run("gen", [sys.executable, str(Path(__file__).resolve()), "attack", "--creds", str(creds),
                                       "--mission", mission, "--who", who, "--attacks", ",".join(names)], timeout=300,
                               count=False)
                for line in ran.stdout.strip().splitlines():
                    verdicts.append(json.loads(line))
                (workdir / f"attacker-{who}.stderr").write_text(ran.stderr)
                if ran.returncode:
                    verdicts.append({"attack": "(attacker)", "who": who, "ok": False,
                                     "why": ran.stderr.strip().splitlines()[-1:] or ["exit " + str(ran.returncode)]})
            probed = host.run("hub", [sys.executable, str(Path(__file__).resolve()), "view-probe", "--url", url],
                              count=False)
            verdicts += [json.loads(line) for line in probed.stdout.strip().splitlines()]
            if probed.returncode:
                verdicts.append({"attack": "(view probe)", "who": "view", "ok": False,
                                 "why": probed.stderr.strip().splitlines()[-1:]})
            stop.set()
            generator.join()
            coordinator.wait(timeout=240)
            stderr = (workdir / "coordinator.stderr").read_text()
            if coordinator.returncode:
                raise NetBedError(f"the coordinator exited with {coordinator.returncode}: {stderr[-300:]}")
            result = json.loads(out.read_text())
        finally:
            stop.set()
            host.close()
    view_stderr = (workdir / "view.stderr").read_text()
    verdicts.append({"attack": "no traceback on the view's terminal", "who": "view",
                     "ok": "Traceback" not in view_stderr and 'File "' not in view_stderr
                     and not any(line.startswith(" ") for line in view_stderr.splitlines()),   # one line each
                     "why": view_stderr.strip()[-300:]})
    figures = checks(result)
    tasks = {task["id"]: task for task in result["tasks"]}
    accepted = [reply["id"] for reply in replies if reply.get("status") == "accepted"]
    undone = [task_id for task_id in accepted if tasks.get(task_id, {}).get("status") != "completed"]
    out_now = {robot["id"] for robot in result["robots"] if robot["failed_at"] is not None}
    alerted = {alert["robot"] for alert in result.get("alerts", []) if alert["alert"] == "taken out"}
    lease = LEASE_MS / 1000
    print(f"deploy check: commands on the hub {host.commands.get('hub', 0)}, on each robot's host "
          f"{max(host.commands.get(r, 0) for r in ROBOTS)}; load average "
          f"{' '.join(f'{value:.2f}' for value in os.getloadavg())}")
    print("\n| attacker | attack | verdict | longest tick gap (s) |")
    print("| --- | --- | --- | --- |")
    for verdict in verdicts:
        gap = verdict.get("longest_gap_s")
        ok = verdict["ok"] and (gap is None or gap <= lease)
        verdict["passed"] = ok
        why = "" if ok else f" ({verdict.get('why') or f'a stall of {gap} s'})"
        print(f"| {verdict['who']} | {verdict['attack']} | {'pass' if ok else 'FAIL'}{why} | "
              f"{'-' if gap is None else gap} |")
    mission_ok = (figures["completed"] and not figures["lost"] and not figures["twice"] and not figures["violations"]
                  and not undone and out_now == alerted == {"r1"} and "no report from" not in stderr)
    print(f"\nmission: completed {figures['completed']}, accepted tasks not done {figures['lost'] + len(undone)} "
          f"(generator: {len(accepted)} accepted of {len(replies)}), done twice {figures['twice']}, checker "
          f"violations {figures['violations']}, robots out {sorted(out_now)} (taken out with an alert: "
          f"{sorted(alerted)}), a step timeout waited out: {'no report from' in stderr}")
    passed = mission_ok and all(verdict["passed"] for verdict in verdicts)
    print(f"verdict: {'PASS' if passed else 'FAIL'}")
    return 0 if passed else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what")
    one = sub.add_parser("attack", help="(inside a namespace) one attacker's run")
    one.add_argument("--creds", type=Path, required=True)
    one.add_argument("--mission", required=True)
    one.add_argument("--who", required=True)
    one.add_argument("--attacks", required=True)
    probe = sub.add_parser("view-probe", help="(inside the hub's namespace) knock on the live view's doors")
    probe.add_argument("--url", required=True)
    nobody = sub.add_parser("stranger", help="(inside a namespace) try to get in without the credential")
    nobody.add_argument("--creds", type=Path, required=True)
    parser.add_argument("--keep", type=Path, help="keep the deployment's files (logs, result) in this folder")
    args = parser.parse_args()
    if args.what == "attack":
        return attack(args.creds, args.mission, args.who, args.attacks.split(","))
    if args.what == "view-probe":
        return view_probe(args.url)
    if args.what == "stranger":
        why = stranger(args.creds)
        print(why or "refused: no credential, a wrong password")
        return 0 if why is None else 1
    why = NetBed.available()
    if why is not None:
        print(f"deploy check: {why}", file=sys.stderr)
        return 2
    try:
        if args.keep is not None:
            args.keep.mkdir(parents=True, exist_ok=True)
            return check(args.keep)
        with tempfile.TemporaryDirectory(prefix="deploy-check-") as scratch:
            return check(Path(scratch))
    except NetBedError as error:
        print(f"deploy check: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
