"""Launched fleets against the simulator: does `tsotan launch` at 50 robots decide what `tsotan simulate` does?

For each seed it simulates the mission once, then launches it (coordinator +
one agent process per robot on loopback TCP) at each ``tick_s``, and prints,
per run: whether it completed with every task done, the independent path
check, the makespan against the simulated one, the cost gathers that missed
replies (``gathers`` in the result), whether Ω ≤ J held after every decision,
and the wall time. With ``--baseline DIR`` (another checkout, e.g. the code
before a change) the same launches run on that code too, side by side.

    python scripts/bench_fleet_launch.py [--config configs/fleet-50-random-64.toml] [--seeds 3 4 5]
        [--ticks 0.3 0] [--baseline /path/to/old/checkout] [--out figures.json]

Targets (issue 16): completes, every task done, checks pass, makespan within
5 % of the simulated one, on three seeds, at tick_s = 0.3 and at 0.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tsotan_dist.result_validation import executed_path_violations  # noqa: E402


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _with_tick(config: Path, tick_s: float, folder: Path) -> Path:
    """A copy of `config` with mission.tick_s set and the map path made absolute."""
    text = config.read_text()
    text = re.sub(r'^file = "([^"]+)"', lambda m: f'file = "{(config.parent / m.group(1)).resolve()}"', text,
                  flags=re.M)
    text = re.sub(r"^tick_s = .*$", f"tick_s = {tick_s}", text, flags=re.M)
    if f"tick_s = {tick_s}" not in text:
        text = text.replace("[mission]", f"[mission]\ntick_s = {tick_s}")
    copy = folder / f"{config.stem}-tick{tick_s}.toml"
    copy.write_text(text)
    return copy


def _run(code: Path, args: list[str], log: Path) -> tuple[int, float]:
    env = dict(os.environ, PYTHONPATH=str(code))
    began = time.perf_counter()
    with log.open("w") as stderr:
        process = subprocess.run([sys.executable, "-m", "tsotan_dist", *args], cwd=code, env=env,
                                 stdout=subprocess.DEVNULL, stderr=stderr)
    return process.returncode, time.perf_counter() - began


def _last_error(log: Path) -> str:
    lines = [line for line in log.read_text().splitlines() if "Error" in line or "error" in line]
    return lines[-1][:160] if lines else ""


def summarize(result: dict, simulated: dict) -> dict:
    done = sum(task["status"] == "completed" for task in result["tasks"])
    gathers = result.get("gathers", {})
    return {"completed": result["completed"], "done": done, "tasks": len(result["tasks"]),
            "violations": len(executed_path_violations(result)), "makespan": result["makespan"],
            "vs_simulated": round(result["makespan"] / simulated["makespan"] - 1, 4),
            "omega_le_J": all(b["omega"] <= b["assignment_makespan"] + 1e-6 for b in result["bounds"]),
            "gathers_missing": gathers.get("with_missing"), "replies_missing": gathers.get("missing_replies"),
            "invariant_repairs": sum(e["type"] == "invariant_violated" for e in result["events"])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=REPO / "configs" / "fleet-50-random-64.toml")
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    parser.add_argument("--ticks", type=float, nargs="+", default=[0.3, 0.0])
    parser.add_argument("--baseline", type=Path, help="another checkout to launch the same missions with")
    parser.add_argument("--out", type=Path, help="write the figures as JSON here")
    args = parser.parse_args()
    codes = [("this", REPO)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        for seed in args.seeds:
            sim_out = folder / f"sim-{seed}.json"
            code, wall = _run(REPO, ["simulate", str(_with_tick(args.config, 0.0, folder)), "--seed", str(seed),
                                     "--quiet", "--out", str(sim_out)], folder / "sim.log")
            simulated = json.loads(sim_out.read_text())
            print(f"seed {seed}: simulate makespan {simulated['makespan']} ({wall:.0f} s)", flush=True)
            for tick_s in args.ticks:
                config = _with_tick(args.config, tick_s, folder)
                for name, checkout in codes:
                    out, log = folder / f"launch-{name}-{seed}-{tick_s}.json", folder / f"launch-{name}.log"
                    out.unlink(missing_ok=True)
                    exit_code, wall = _run(checkout, ["launch", str(config), "--seed", str(seed), "--out", str(out),
                                                      "--mission", f"bench-{uuid.uuid4().hex[:8]}",
                                                      "--listen", f"tcp/127.0.0.1:{_free_port()}"], log)
                    row = {"code": name, "seed": seed, "tick_s": tick_s, "exit": exit_code, "wall_s": round(wall, 1)}
                    if out.exists():
                        row.update(summarize(json.loads(out.read_text()), simulated))
                    else:
                        row["error"] = _last_error(log)
                    rows.append(row)
                    print("  " + "  ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    if args.out:
        args.out.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
