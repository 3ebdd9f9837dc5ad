"""The dense-crowd targets of issue 23, side by side: this checkout, optionally a baseline checkout,
optionally peer MAPF solvers the user has (never shipped, never required).

Each instance is one goal per agent, 4-connected, radius 0.3 (classic vertex and swap conflicts),
classic goal semantics. It is written as a `tsotan paths` instance and run in a fresh process
(``python -m tsotan_dist paths``) with the default planner and each seed; a baseline checkout
(``--baseline DIR``, e.g. a ``git archive main`` copy) runs the same file with ``--planner lacam``
(its fastest planner on these instances) under ``--timeout``, once per instance (it has no
``--seed``). Every answer is checked by this
checkout's independent validator. Columns: the planner's own ``runtime_s`` (planning and
executing, the figure the targets are about), the process's wall time (with interpreter start and
loading the compiled core), sum of costs over its lower bound (each agent's shortest path) and the
target.

Peers (``--peer NAME=COMMAND``) get a MovingAI ``.map`` and ``.scen`` of the same instance; COMMAND
is a template with ``{map}``, ``{scen}``, ``{k}``, ``{out}`` and ``{seed}``, e.g. for lacam3
``--peer lacam3='/opt/lacam3/build/main -m {map} -i {scen} -N {k} -o {out} -s {seed} -t 60 -v 0'``
(``soc=`` and ``comp_time=`` (ms) are read from ``{out}`` when it has them, the wall time
otherwise). The ratio column is this checkout's time and sum of costs over the peer's.

    python scripts/bench_paths_targets.py
    python scripts/bench_paths_targets.py --only r32 --seeds 0 1 --baseline /tmp/main-copy
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tsotan_dist.generators import warehouse_map, warehouse_scenario  # noqa: E402
from tsotan_dist.maps import largest_component, read_map, to_movingai  # noqa: E402
from tsotan_dist.paths import lower_bound, validate_paths  # noqa: E402
from tsotan_dist.paths.instance import parse_instance  # noqa: E402

sys.path.insert(0, str(REPO / "scripts"))
# The maps' folder and the .scen reader are bench_paths.py's (this script is its --targets mode).
from bench_paths import MOVINGAI, scenario_pairs  # noqa: E402

# (label, map, K, target seconds): the targets.
TARGETS = (
    ("r32", "random-32-32-20", 100, 0.5), ("r32", "random-32-32-20", 200, 1.5),
    ("r32", "random-32-32-20", 300, 3.0), ("r32", "random-32-32-20", 400, 5.0),
    ("r32", "random-32-32-20", 500, 30.0), ("r32", "random-32-32-20", 600, 30.0),
    ("large", "den520d", 500, None), ("large", "warehouse-200-120", 1000, None), ("large", "ost003d", 300, None),
)
def instance(name: str, count: int):
    """(grid, pairs): the .scen file's first K pairs when it has enough, else K distinct random starts and
    goals on the largest component (seeded by K), or a warehouse scenario; None if the map is missing."""
    if name == "warehouse-200-120":
        grid = warehouse_map(200, 120)
        return grid, warehouse_scenario(grid, count, np.random.default_rng(0))
    path = MOVINGAI / f"{name}.map"
    if not path.exists():
        return None
    grid = read_map(path)
    pairs = scenario_pairs(name)
    if len(pairs) >= count:
        return grid, pairs[:count]
    component = largest_component(grid.passable())
    free = [(int(x), int(y)) for y, x in zip(*np.nonzero(component))]
    rng = np.random.default_rng(count)
    starts, goals = rng.choice(len(free), count, replace=False), rng.choice(len(free), count, replace=False)
    return grid, [(free[a], free[b]) for a, b in zip(starts, goals)]


def write_instance(grid, pairs, folder: Path, stem: str) -> Path:
    data = {"map": {"rows": list(grid.rows)}, "window": 10, "horizon": 5,
            "agents": [{"id": f"r{k}", "start": list(s), "goals": [list(g)], "radius": 0.3}
                       for k, (s, g) in enumerate(pairs)]}
    path = folder / f"{stem}.json"
    path.write_text(json.dumps(data))
    (folder / f"{stem}.map").write_text(to_movingai(grid))
    lines = ["version 1"] + [f"0\t{stem}.map\t{grid.width}\t{grid.height}\t{s[0]}\t{s[1]}\t{g[0]}\t{g[1]}\t0"
                             for s, g in pairs]
    (folder / f"{stem}.scen").write_text("\n".join(lines) + "\n")
    return path


def run_tsotan(root: Path, path: Path, args: list[str], timeout: float):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), *filter(None, [os.environ.get("PYTHONPATH")])]))
    began = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-m", "tsotan_dist", "paths", str(path), *args], cwd=root, env=env,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, timeout
    wall = time.perf_counter() - began
    try:
        return json.loads(done.stdout), wall
    except json.JSONDecodeError:
        return {"error": (done.stderr.strip().splitlines() or ["no output"])[-1]}, wall


def run_peer(template: str, folder: Path, stem: str, count: int, seed: int, timeout: float):
    out = folder / f"{stem}.{seed}.peer.txt"
    command = template.format(map=folder / f"{stem}.map", scen=folder / f"{stem}.scen", k=count, out=out, seed=seed)
    began = time.perf_counter()
    try:
        subprocess.run(shlex.split(command), capture_output=True, text=True, timeout=timeout, cwd=folder)
    except subprocess.TimeoutExpired:
        return None, None
    wall = time.perf_counter() - began
    soc = seconds = None
    if out.exists():
        for line in out.read_text().splitlines():
            key, _, value = line.partition("=")
            if key == "soc":
                soc = int(value)
            elif key == "comp_time":
                seconds = float(value) / 1000.0
    return (seconds if seconds is not None else wall), soc


def cell(answer, agents, bound):
    """(time, soc, soc/LB, status) of one tsotan answer."""
    if answer is None:
        return None, None, None, "timeout"
    if "error" in answer:
        return None, None, None, "error: " + answer["error"][:40]
    paths = [[tuple(c) for c in p] for p in answer["paths"]]
    violations = validate_paths(agents, paths, check_goals=answer["completed"])
    status = "solved" if answer["completed"] and not violations else ("INVALID" if violations else "unsolved")
    return answer["runtime_s"], answer["sum_of_costs"], answer["sum_of_costs"] / bound, status


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--only", choices=("r32", "large"), help="only the random-32-32-20 or the large-map targets")
    parser.add_argument("--agents", nargs="+", type=int, help="only these K")
    parser.add_argument("--baseline", type=Path, help="a checkout of the code to compare with (run with --planner lacam)")
    parser.add_argument("--planner", default=None, help="this checkout's planner (default: its default)")
    parser.add_argument("--peer", action="append", default=[], metavar="NAME=COMMAND",
                        help="a peer solver's command template (see the module docstring); repeatable")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per run before it counts as failed")
    args = parser.parse_args(argv)
    peers = [p.split("=", 1) for p in args.peer]
    if any(len(p) != 2 for p in peers):
        parser.error("--peer takes NAME=COMMAND")
    header = (f"{'instance':<24} {'seed':>4} {'target s':>8} | {'runtime s':>9} {'wall s':>7} {'SOC':>7} {'soc/LB':>6} "
              f"{'status':<8}")
    if args.baseline:
        header += f" | {'base s':>7} {'base soc/LB':>11} {'base':<8}"
    for name, _ in peers:
        header += f" | {name + ' s':>9} {name + ' soc':>9} {'t ratio':>7} {'soc ratio':>9}"
    print(header)
    print("-" * len(header), flush=True)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for label, name, count, target in TARGETS:
            if (args.only and label != args.only) or (args.agents and count not in args.agents):
                continue
            made = instance(name, count)
            if made is None:
                print(f"{name} K={count}: map missing under {MOVINGAI}")
                continue
            stem = f"{name}-{count}"
            path = write_instance(*made, folder, stem)
            agents = list(parse_instance(json.loads(path.read_text())).agents)
            bound = max(1, sum(lower_bound(a) for a in agents))
            for seed in args.seeds:
                mine = ["--seed", str(seed)] + (["--planner", args.planner] if args.planner else [])
                answer, wall = run_tsotan(REPO, path, mine, args.timeout)
                seconds, soc, ratio, status = cell(answer, agents, bound)
                bad += status == "INVALID"
                row = (f"{stem:<24} {seed:>4} {target if target else '-':>8} | {_num(seconds, 9, 2)} "
                       f"{_num(wall, 7, 2)} {_num(soc, 7, 0)} {_num(ratio, 6, 3)} {status:<8}")
                if args.baseline and seed != args.seeds[0]:
                    row += f" | {'(seed-free)':>21}"
                elif args.baseline:
                    answer, _ = run_tsotan(args.baseline, path, ["--planner", "lacam"], args.timeout)
                    b_seconds, _, b_ratio, b_status = cell(answer, agents, bound)
                    row += f" | {_num(b_seconds, 7, 2)} {_num(b_ratio, 11, 3)} {b_status:<8}"
                for _, template in peers:
                    p_seconds, p_soc = run_peer(template, folder, stem, count, seed, args.timeout)
                    t_ratio = seconds / p_seconds if seconds and p_seconds else None
                    s_ratio = soc / p_soc if soc and p_soc else None
                    row += (f" | {_num(p_seconds, 9, 2)} {_num(p_soc, 9, 0)} {_num(t_ratio, 7, 2)} "
                            f"{_num(s_ratio, 9, 3)}")
                print(row, flush=True)
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 1 if bad else 0


def _num(value, width: int, digits: int) -> str:
    return f"{'-':>{width}}" if value is None else f"{value:>{width}.{digits}f}"


if __name__ == "__main__":
    sys.exit(main())
