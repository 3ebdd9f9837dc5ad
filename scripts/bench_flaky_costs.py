"""Randomized missions against misbehaving cost transports: does anything ever raise or break Ω?

Each mission draws (from its seed) a team size of 6, 12, 25 or 50 robots, the
tsotan or the complete method, and how the transport misbehaves; then it runs
in one process with the simulator's world. In-process missions lose replies
through `FlakyCostSource` (lost replies, robots stalled for several rounds);
``--zenoh K`` more missions gather over a loopback Zenoh hub from
`MisbehavingRobots` stand-ins (replies dropped, late, twice, stale). It prints,
per kind, missions run, exceptions, incomplete missions, path violations,
decisions with Ω > J, invariant repairs, and replies missed.

    python scripts/bench_flaky_costs.py [--missions 200] [--zenoh 20] [--seed 0]

Target (issue 16): 0 exceptions in 200 missions; Ω ≤ J after every decision.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
import traceback
import uuid
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tsotan_dist.config import spec_from_dict  # noqa: E402
from tsotan_dist.cost_source import LocalCostSource  # noqa: E402
from tsotan_dist.flaky_costs import FlakyCostSource  # noqa: E402
from tsotan_dist.graphs import RobotGraph  # noqa: E402
from tsotan_dist.mission import build_mission  # noqa: E402
from tsotan_dist.policy import TsotanPolicy  # noqa: E402
from tsotan_dist.result_validation import executed_path_violations  # noqa: E402
from tsotan_dist.runner import mission_result, run_mission  # noqa: E402
from tsotan_dist.simulator import SimulatedWorld  # noqa: E402

SIZES = {6: (16, 6, 6), 12: (20, 10, 10), 25: (26, 20, 20), 50: (34, 40, 30)}   # map side, initial, queued


def draw_mission(rng: np.random.Generator, seed: int):
    robots = int(rng.choice(sorted(SIZES)))
    side, initial, queued = SIZES[robots]
    method = str(rng.choice(["tsotan", "complete"]))
    spec = spec_from_dict({"map": {"generator": "random", "width": side, "height": side, "obstacle_density": 0.1,
                                   "seed": int(rng.integers(100))},
                           "robots": {"count": robots},
                           "tasks": {"initial": initial, "queued": queued, "probability": 0.5},
                           "tsotan": {"method": method, "execution_horizon": 5, "planning_window": 10}})
    return build_mission(spec, seed), f"{robots} robots, {method}"


def judge(result: dict) -> Counter:
    return Counter(incomplete=not result["completed"] or any(t["status"] != "completed" for t in result["tasks"]),
                   violations=len(executed_path_violations(result)),
                   omega_above_J=sum(b["omega"] > b["assignment_makespan"] + 1e-6 for b in result["bounds"]),
                   repairs=sum(e["type"] == "invariant_violated" for e in result["events"]),
                   missed=result["gathers"]["missing_replies"], asked=result["gathers"]["asked"])


def in_process(seed: int) -> tuple[Counter, str]:
    rng = np.random.default_rng(seed)
    setup, what = draw_mission(rng, seed)
    graphs = {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}
    loss, stall = float(rng.uniform(0, 0.6)), float(rng.uniform(0, 0.3))
    source = FlakyCostSource(LocalCostSource(graphs), rng, loss=loss, stall=stall)
    policy = TsotanPolicy(setup.params, setup.grid, setup.robots, source)
    return judge(mission_result(run_mission(setup, policy, SimulatedWorld(setup)))), \
        f"{what}, loss {loss:.2f}, stall {stall:.2f}"


def over_zenoh(seed: int, hub, client, mission: str) -> tuple[Counter, str]:
    from tsotan_dist.keys import MissionKeys
    from tsotan_dist.transport.gather import ZenohCostSource
    from tsotan_dist.transport.misbehaving import ACTIONS, MisbehavingRobots

    rng = np.random.default_rng(seed)
    setup, what = draw_mission(rng, seed)
    keys = MissionKeys(f"{mission}-{seed}")
    odds = {"reply": 1.5, **{a: float(rng.uniform(0, 1)) for a in ACTIONS[1:]}}
    with MisbehavingRobots(client, keys, setup.grid, setup.robots, rng, odds, late_s=0.6) as stand_ins:
        stand_ins.wait_declared(hub)
        policy = TsotanPolicy(setup.params, setup.grid, setup.robots, ZenohCostSource(hub, keys, timeout_s=0.5))
        result = mission_result(run_mission(setup, policy, SimulatedWorld(setup)))
    return judge(result), f"{what}, odds " + ", ".join(f"{a} {w:.2f}" for a, w in odds.items())


def report(kind: str, runs: list[tuple[Counter | None, str, float]]) -> None:
    total = sum((c for c, _, _ in runs if c is not None), Counter())
    exceptions = sum(c is None for c, _, _ in runs)
    print(f"{kind}: {len(runs)} missions, {exceptions} exceptions, {total['incomplete']} incomplete, "
          f"{total['violations']} path violations, {total['omega_above_J']} decisions with Omega > J, "
          f"{total['repairs']} invariant repairs; {total['missed']} of {total['asked']} replies missed; "
          f"{sum(s for _, _, s in runs):.0f} s", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--missions", type=int, default=200, help="in-process missions")
    parser.add_argument("--zenoh", type=int, default=20, help="missions over a loopback Zenoh hub")
    parser.add_argument("--seed", type=int, default=0, help="the first mission's seed")
    args = parser.parse_args()
    # Every missed reply is a WARNING line; only what would be a bug (ERROR: an invariant repaired) is shown.
    logging.basicConfig(level=logging.ERROR)

    def run(kind: str, count: int, mission_of) -> None:
        runs = []
        for seed in range(args.seed, args.seed + count):
            began = time.perf_counter()
            try:
                counts, what = mission_of(seed)
            except Exception:   # noqa: BLE001 - counting exceptions is the point
                counts, what = None, traceback.format_exc().splitlines()[-1]
                print(f"  seed {seed}: EXCEPTION {what}", flush=True)
            runs.append((counts, what, time.perf_counter() - began))
            if counts is not None and (counts["incomplete"] or counts["violations"] or counts["omega_above_J"]
                                       or counts["repairs"]):
                print(f"  seed {seed} ({what}): {dict(counts)}", flush=True)
        report(kind, runs)

    run("in-process (FlakyCostSource)", args.missions, in_process)
    if args.zenoh:
        from tsotan_dist.transport.sessions import SessionOptions, client_config, hub_config, open_session

        with tempfile.TemporaryDirectory(prefix="tz", dir="/tmp") as folder:
            endpoint = f"unixsock-stream/{folder}/z.sock"
            with open_session(hub_config([endpoint], SessionOptions())) as hub, \
                    open_session(client_config([endpoint], SessionOptions())) as client:
                mission = f"flaky-{uuid.uuid4().hex[:8]}"
                run("over Zenoh (MisbehavingRobots)", args.zenoh, lambda seed: over_zenoh(seed, hub, client, mission))
    return 0


if __name__ == "__main__":
    sys.exit(main())
