"""Tasks of two errands against the same mission with one-errand tasks, side by side in one run (grid motion).

``warehouse-100``: 100 robots, 200 initial + 400 queued tasks at p = 1 on the generated 200x120 warehouse
of scripts/bench_fleet.py; the two-errand mission draws the same first errands and release times (later
errands are drawn after them) and adds one random free cell to each task. Each row: simulate's wall
time, peak RSS, computation (runtime + initial), its gather / solve / plan split, makespan, tasks done
and executed-path violations (errands reached in order included). Optional ``--code`` runs another
checkout's one-errand mission too (the paper-side "no slower" check).

    python scripts/bench_errands.py [--robots 100 --initial 200 --queued 400] [--code /tmp/base] [--out f.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from bench_fleet import config_text, simulate  # noqa: E402
from tsotan_dist.generators import warehouse_map  # noqa: E402
from tsotan_dist.maps import to_movingai  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--initial", type=int, default=200)
    parser.add_argument("--queued", type=int, default=400)
    parser.add_argument("--errands", type=int, default=2, help="errands of each task in the second mission")
    parser.add_argument("--code", type=Path, default=None, help="another checkout to run the one-errand mission with")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        (folder / "warehouse.map").write_text(to_movingai(warehouse_map(200, 120)))
        base = config_text("errands", f'file = "{folder / "warehouse.map"}"', args.robots, args.initial, args.queued)
        chained = base.replace("probability = 1.0\n", f"probability = 1.0\nerrands = {args.errands}\n")
        runs = [("one errand", REPO, base), (f"{args.errands} errands", REPO, chained)]
        if args.code is not None:
            runs.insert(0, (f"one errand ({args.code})", args.code, base))
        for label, code, text in runs:
            config = folder / f"{len(rows)}.toml"
            config.write_text(text)
            rows[label] = simulate(code, config, folder / f"{len(rows)}.json")
            print(f"{label:>28}: {json.dumps(rows[label])}", flush=True)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    one, two = rows["one errand"], rows[f"{args.errands} errands"]
    if "computation_s" in one and "computation_s" in two:
        print(f"computation ratio {two['computation_s'] / one['computation_s']:.2f} (target <= 2), "
              f"peak memory {two['peak_mib']} MiB (target <= 1536)")
    if args.out is not None:
        args.out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
