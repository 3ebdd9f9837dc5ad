"""What security costs: `tsotan launch` wall time, this checkout (authenticated by default, and --insecure)
against a baseline checkout, runs interleaved so that the machine's noise hits all alike.

    python scripts/bench_security.py --baseline /work/main [--runs 5] [CONFIG]

Each run is a whole ``tsotan launch`` (interpreter starts, hub, agents, the mission, the result), timed
from the outside; the result's own ``wall_s`` (the mission loop) is printed too. The baseline runs with
its own code (``PYTHONPATH=<baseline>``), read-only: results go to a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def launch_once(code: Path, config: str | None, folder: Path, name: str, extra: list[str]) -> tuple[float, float]:
    out = folder / f"{name}.json"
    endpoint = f"unixsock-stream/{folder}/{name}.sock"
    command = [sys.executable, "-m", "tsotan_dist", "launch", *([config] if config else []), "--listen", endpoint,
               "--mission", name, "--out", str(out), *extra]
    began = time.perf_counter()
    subprocess.run(command, cwd=folder, env=dict(os.environ, PYTHONPATH=str(code)), check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    elapsed = time.perf_counter() - began
    result = json.loads(out.read_text())
    if not result["completed"]:
        raise RuntimeError(f"{name}: the mission did not complete: {result['stopped_reason']}")
    return elapsed, result["wall_s"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("config", nargs="?", help="mission config (default: the built-in mission)")
    parser.add_argument("--baseline", type=Path, required=True, help="a checkout to compare with, e.g. /work/main")
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    config = str(Path(args.config).resolve()) if args.config else None
    variants = {"baseline": (args.baseline.resolve(), []), "secure": (REPO, []), "insecure": (REPO, ["--insecure"])}
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
    folder = Path(tempfile.mkdtemp(prefix="bs", dir="/tmp"))
    try:
        for run in range(args.runs):
            for name, (code, extra) in variants.items():
                times[name].append(launch_once(code, config, folder, f"{name}{run}", extra))
                print(f"run {run} {name}: {times[name][-1][0]:.2f} s", file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    base = statistics.median(t for t, _ in times["baseline"])
    print(f"tsotan launch {args.config or '(built-in mission)'}, {args.runs} interleaved runs each, median "
          f"[min..max] of the whole command; the mission loop's wall_s in brackets:")
    for name, rows in times.items():
        whole = [t for t, _ in rows]
        loop = statistics.median(w for _, w in rows)
        change = 100 * (statistics.median(whole) / base - 1)
        print(f"  {name:8}: {statistics.median(whole):6.2f} s [{min(whole):.2f}..{max(whole):.2f}]  "
              f"(wall_s {loop:.2f} s)  {change:+5.1f} % vs baseline")
    return 0


if __name__ == "__main__":
    sys.exit(main())
