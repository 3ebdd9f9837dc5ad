"""The launch rows of the scale ladder (issue 21): `tsotan launch` of bench_scale.py's mission, one size at a time.

Each row launches the ladder's mission (`bench_scale.mission_config`: a warehouse map at ≈ 150 free cells
per robot, 2 initial + 4 queued tasks per robot, p = 1) with a coordinator and its agents on loopback TCP,
at one ``tick_s`` and ``--robots-per-process K``, and prints: how long until every robot was up, the
wall time, whether it completed with every task done, the independent path check, the robots counted
failed (none is killed, so each one is falsely lost), late ticks, the median window gather, the peak
summed PSS of the launcher and everything it started (sampled every 0.5 s), messages dropped for a wrong
key and "cannot reach the hub" lines (from everyone's stderr), and with ``--compare`` whether the
result is the one ``tsotan simulate`` gives for the same seed (without timings). The load average is
printed with each row: run it alone, under the heavy lock.

    flock /tmp/tsotan-heavy.lock python3 scripts/bench_scale_launch.py --sizes 200 --ticks 0 0.5
    flock /tmp/tsotan-heavy.lock python3 scripts/bench_scale_launch.py --sizes 1000 --ticks 1.0 --per-process 50
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from bench_fleet import follow_launch  # noqa: E402
from bench_scale import mission_config  # noqa: E402


def _toml_value(value) -> str:
    return json.dumps(value) if isinstance(value, str) else str(value).lower() if isinstance(value, bool) \
        else repr(value)


def mission_toml(robots: int, tick_s: float) -> str:
    config = mission_config(robots)
    config["mission"] = {"name": f"scale-{robots}", "tick_s": tick_s}
    lines = [f"{key} = {_toml_value(value)}" for key, value in config.items() if not isinstance(value, dict)]
    for table, values in config.items():
        if isinstance(values, dict):
            lines += [f"[{table}]", *(f"{key} = {_toml_value(value)}" for key, value in values.items())]
    return "\n".join(lines) + "\n"


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def launch_row(robots: int, tick_s: float, per_process: int, folder: Path, agent_wait_s: float) -> dict:
    config = folder / f"scale-{robots}-{tick_s}.toml"
    config.write_text(mission_toml(robots, tick_s))
    out = folder / f"scale-{robots}-{tick_s}-{per_process}.json"
    log = folder / f"scale-{robots}-{tick_s}-{per_process}.stderr"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    began = time.perf_counter()
    with open(log, "w") as stderr:
        process = subprocess.Popen([sys.executable, "-m", "tsotan_dist", "launch", str(config), "--out", str(out),
                                    "--mission", f"scale-{uuid.uuid4().hex[:8]}",
                                    "--listen", f"tcp/127.0.0.1:{_free_port()}", "--agent-wait", str(agent_wait_s),
                                    "--robots-per-process", str(per_process)],
                                   cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=stderr, text=True)
    seen = follow_launch(process, began)
    text = log.read_text(errors="replace")
    row = {"robots": robots, "tick_s": tick_s, "per_process": per_process, "exit": process.returncode,
           "up_s": seen["up_s"], "wall_s": round(time.perf_counter() - began, 1),
           "peak_pss_mib": round(seen["peak_pss_mib"]),
           "wrong_key": text.count("published on another key"),
           "cannot_reach_hub": text.count("cannot reach the hub"),
           "load": [round(v, 1) for v in os.getloadavg()]}
    if not out.exists():
        row["error"] = (text.strip().splitlines() or ["no result"])[-1][:200]
        return row
    from tsotan_dist.result_validation import executed_path_violations
    result = json.loads(out.read_text())
    windows = [b for b in result.get("bounds", []) if b.get("decision") != "initial" and "split" in b]
    gathers = [b["split"]["gather"] for b in windows]
    row.update({"completed": result["completed"], "makespan": result["makespan"],
                "done": f"{sum(t['status'] == 'completed' for t in result['tasks'])}/{len(result['tasks'])}",
                "violations": len(executed_path_violations(result)),
                "robots_failed": sum(e.get("type") == "robot_failed" for e in result.get("events", [])),
                "late_ticks": result.get("clock", {}).get("late_ticks"),
                "median_gather_ms": round(1000 * statistics.median(gathers)) if gathers else None,
                "incidents": result.get("incidents", {}).get("count"),
                "result": str(out)})
    return row


def same_as_simulate(row: dict, robots: int, tick_s: float) -> bool | None:
    """Whether the launched result equals `tsotan simulate`'s for the same mission and seed (no timings)."""
    from tsotan_dist.config import spec_from_dict
    from tsotan_dist.runner import mission_result, without_timings
    from tsotan_dist.simulator import simulate
    if "result" not in row:
        return None
    config = mission_config(robots)
    config["mission"] = {"name": f"scale-{robots}", "tick_s": tick_s}
    simulated = mission_result(simulate(spec_from_dict(config)))
    launched = json.loads(Path(row["result"]).read_text())

    def comparable(result):
        return {k: v for k, v in without_timings(result).items() if k not in {"transport", "mission"}}
    return comparable(launched) == comparable(simulated)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", nargs="+", type=int, default=[200])
    parser.add_argument("--ticks", nargs="+", type=float, default=[0.0, 0.5])
    parser.add_argument("--per-process", nargs="+", type=int, default=[1],
                        help="--robots-per-process values to launch with (default 1)")
    parser.add_argument("--agent-wait", type=float, default=300.0)
    parser.add_argument("--compare", action="store_true", help="also simulate and compare (tick_s = 0 rows)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        for robots in args.sizes:
            for tick_s in args.ticks:
                for per_process in args.per_process:
                    row = launch_row(robots, tick_s, per_process, Path(scratch), args.agent_wait)
                    if args.compare:
                        row["same_as_simulate"] = same_as_simulate(row, robots, tick_s)
                    row.pop("result", None)
                    print(json.dumps(row), flush=True)
    print(f"cores: {os.cpu_count()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
