"""Fleet-size missions side by side with a baseline checkout: wall time, computation, peak memory.

Simulate (one process; peak RSS from the kernel's accounting of the child):
  * ``warehouse-100``: 100 robots, 200 initial + 400 queued tasks at p = 1 on a
    generated 200x120 warehouse (shelf blocks 10x2 cells, 2-cell aisles, a
    4-cell open border; written to a scratch folder, not shipped);
  * ``den520d-50``: 50 robots on MovingAI's den520d, 100 + 200 tasks at p = 1;
  * ``random64-20``: 20 robots on a random 64x64 map (20 % obstacles), 40 + 100 tasks.
Launch (coordinator + one agent process per robot on loopback TCP):
  * ``launch-50``: 50 robots on a random 128x128 map (20 % obstacles), 100 + 200 tasks:
    seconds until the coordinator reports every robot up, peak memory summed over
    the launcher and all its descendants (proportional set size, so shared pages
    count once), median cost gather of the window decisions (``bounds[].split.gather``);
  * ``launch64-20``: the same for ``random64-20`` launched;
  * ``gather-50``: 50 agents on the 128x128 map, 300 tasks, 40 gathers with one new
    task each (scripts/fleet_gather.py): median and p95 gather, CPU per gather;
  * ``gather-50-lockstep``: the same with the agents a lockstep launch (tick_s = 0)
    starts (``--no-prefetch``: every field computed inside the gather).

    python scripts/bench_fleet.py [--baseline /work/main] [--only warehouse-100 den520d-50 random64-20
        launch-50 launch64-20 gather-50 gather-50-lockstep] [--out figures.json]

Both checkouts run the same missions in one invocation (the machine is noisy).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tsotan_dist.generators import warehouse_map  # noqa: E402
from tsotan_dist.maps import to_movingai  # noqa: E402
from tsotan_dist.result_validation import executed_path_violations  # noqa: E402

MOVINGAI = REPO.parent / "shared" / "benchmarks" / "movingai"
RANDOM_64 = 'generator = "random"\nwidth = 64\nheight = 64\nobstacle_density = 0.2\nseed = 1'
SCENARIOS = ("warehouse-100", "den520d-50", "random64-20", "launch-50", "launch64-20", "gather-50",
             "gather-50-lockstep")


def config_text(name: str, map_lines: str, robots: int, initial: int, queued: int) -> str:
    return (f"seed = 0\n[map]\n{map_lines}\n[robots]\ncount = {robots}\n"
            f"[tasks]\ninitial = {initial}\nqueued = {queued}\nprobability = 1.0\n[mission]\nname = \"{name}\"\n")


def scenarios(folder: Path) -> dict[str, Path]:
    (folder / "warehouse-200x120.map").write_text(to_movingai(warehouse_map(200, 120)))
    texts = {
        "warehouse-100": config_text("warehouse-100", f'file = "{folder / "warehouse-200x120.map"}"', 100, 200, 400),
        "den520d-50": config_text("den520d-50", f'file = "{MOVINGAI / "den520d.map"}"', 50, 100, 200),
        "launch-50": config_text("launch-50", 'generator = "random"\nwidth = 128\nheight = 128\n'
                                 'obstacle_density = 0.2\nseed = 1', 50, 100, 200),
        "random64-20": config_text("random64-20", RANDOM_64, 20, 40, 100),
        "launch64-20": config_text("launch64-20", RANDOM_64, 20, 40, 100),
    }
    paths = {}
    for name, text in texts.items():
        paths[name] = folder / f"{name}.toml"
        paths[name].write_text(text)
    return paths


def summarize(result: dict) -> dict:
    bounds = result.get("bounds", [])
    windows = [b for b in bounds if b.get("decision") != "initial"]
    gathers = [b["split"]["gather"] for b in windows if "split" in b]
    return {"makespan": result["makespan"],
            "done": f"{sum(t['status'] == 'completed' for t in result['tasks'])}/{len(result['tasks'])}",
            "computation_s": round(result["runtime_s"] + result["initial_runtime_s"], 2),
            "initial_s": round(result["initial_runtime_s"], 2),
            "largest_window_s": round(max((b["runtime_s"] for b in windows if "runtime_s" in b), default=0.0), 2),
            "median_gather_ms": round(1000 * statistics.median(gathers), 1) if gathers else None,
            # Where the computation went, summed over every decision (initial one included).
            "split_s": {part: round(sum(b["split"].get(part, 0.0) for b in bounds if "split" in b), 2)
                        for part in ("gather", "solve", "plan")},
            "violations": len(executed_path_violations(result))}


def simulate(code: Path, config: Path, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code))
    began = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-m", "tsotan_dist", "simulate", str(config), "--quiet",
                                "--out", str(out)], cwd=code, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    row = {"wall_s": round(time.perf_counter() - began, 1), "peak_mib": round(usage.ru_maxrss / 1024)}
    if os.waitstatus_to_exitcode(status) not in (0, 1) or not out.exists():
        row["error"] = process.stderr.read().decode()[-300:]
        return row
    process.stderr.read()
    return {**row, **summarize(json.loads(out.read_text()))}


def _descendants(root: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            children.setdefault(int(fields[1]), []).append(int(entry))
    found, stack = [], [root]
    while stack:
        pid = stack.pop()
        found.append(pid)
        stack.extend(children.get(pid, []))
    return found


def _pss_mib(pids: list[int]) -> float:
    total = 0
    for pid in pids:
        try:
            text = Path(f"/proc/{pid}/smaps_rollup").read_text()
        except OSError:
            continue
        match = re.search(r"^Pss:\s+(\d+) kB", text, re.M)
        total += int(match.group(1)) if match else 0
    return total / 1024


def follow_launch(process: subprocess.Popen, began: float) -> dict:
    """Wait for a `tsotan launch` ``process`` (stdout piped, text) to end: ``up_s``, seconds from
    ``began`` until its robots were up (None if never), and ``peak_pss_mib``, its process tree's
    largest summed PSS, sampled every 0.5 s."""
    seen = {"up_s": None, "peak_pss_mib": 0.0}

    def sample() -> None:
        while process.poll() is None:
            seen["peak_pss_mib"] = max(seen["peak_pss_mib"], _pss_mib(_descendants(process.pid)))
            time.sleep(0.5)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    for line in process.stdout:
        if seen["up_s"] is None and "robots are up" in line:
            seen["up_s"] = round(time.perf_counter() - began, 1)
    process.wait()
    sampler.join()
    return seen


def launch(code: Path, config: Path, out: Path) -> dict:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = dict(os.environ, PYTHONPATH=str(code))
    began = time.perf_counter()
    process = subprocess.Popen([sys.executable, "-m", "tsotan_dist", "launch", str(config), "--out", str(out),
                                "--mission", f"fleet-{uuid.uuid4().hex[:8]}", "--listen", f"tcp/127.0.0.1:{port}",
                                "--agent-wait", "300"], cwd=code, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True)
    seen = follow_launch(process, began)
    row = {"wall_s": round(time.perf_counter() - began, 1), "agents_up_s": seen["up_s"],
           "peak_pss_mib": round(seen["peak_pss_mib"])}
    if out.exists():
        row.update(summarize(json.loads(out.read_text())))
    else:
        row["error"] = f"exit {process.returncode}, no result"
    return row


def gather(code: Path, config: Path | None, out: Path, extra: tuple[str, ...] = ()) -> dict:
    """scripts/fleet_gather.py run against ``code`` (it imports only what every checkout has)."""
    env = dict(os.environ, PYTHONPATH=str(code))
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "fleet_gather.py"), "--agents", "50", *extra],
                          cwd=code, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        return {"error": done.stderr[-300:]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def gather_lockstep(code: Path, config: Path | None, out: Path) -> dict:
    """``gather-50`` with the agents a lockstep `tsotan launch` (tick_s = 0) starts: no fields while idle."""
    return gather(code, config, out, ("--no-prefetch",))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", type=Path, help="another checkout (e.g. the code before a change)")
    parser.add_argument("--only", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    parser.add_argument("--out", type=Path, help="write the figures as JSON here")
    args = parser.parse_args()
    codes = ([("baseline", args.baseline.resolve())] if args.baseline else []) + [("this", REPO)]
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        configs = scenarios(folder)
        for name in args.only:
            for label, code in codes:
                out = folder / f"{name}-{label}.json"
                run = (launch if name.startswith("launch") else gather_lockstep if name == "gather-50-lockstep"
                       else gather if name.startswith("gather") else simulate)
                row = {"scenario": name, "code": label, **run(code, configs.get(name), out),
                       "load_1min": round(os.getloadavg()[0], 1)}
                rows.append(row)
                print("  ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    if args.out:
        args.out.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
