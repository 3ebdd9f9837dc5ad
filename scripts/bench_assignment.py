"""Benchmark the task-assignment solvers on paper-like instances (prints a markdown table).

Instances: 50x50 maps from tsotan_dist.generators (random 20 %, office,
forest), 6 robots and M tasks at distinct random free cells, 4-connected unit
speed, costs by tsotan_dist.costs. For every instance: greedy, then ``solve``
for each μ and oracle, and (unless skipped) the Kara–Bektaş MILP bisection
with a per-solve cap. Also times cost generation. One progress line per solve
on stderr.

    python scripts/bench_assignment.py --quick
    python scripts/bench_assignment.py --maps random --sizes 10 20 30 --seeds 5 --out docs/assignment-bench.md

``--ladder`` runs the fleet-scale ladder instead: N robots × M tasks on a random 20 % map of the given
side (default 20x100 on 64×64, 50x200 and 100x400 on 128×128), robots and tasks on distinct random free
cells, one shared graph; for each budget, side by side on the same instance: ``solve`` (ours), OR-Tools
routing (one vehicle per robot with its own matrix via RegisterTransitMatrix, open routes to free dummy
ends, a global span cost, PARALLEL_CHEAPEST_INSERTION then guided local search, the same budget as its
search limit; its model building comes on top and is in its wall time) and greedy.

    python scripts/bench_assignment.py --ladder --seeds 5 --budgets 1 10

With ``--ladder --mus 1 1.05 --no-routing`` each budget runs ``solve`` at every μ, side by side with
``plain_pyvrp_bisection`` (a plain PyVRP bisection on ``max_distance``, what a user of the engine alone
would write) instead of OR-Tools; the table then compares each μ with μ = 1 and with that bisection.

    python scripts/bench_assignment.py --ladder --mus 1 1.05 --no-routing --ladder-sizes 50x200x128 100x400x128

``--partial`` times partial reassignment at scale (default 50 robots × 300 open tasks on 128×128, seeds
0..2): the first M − k tasks are assigned by greedy as the previous routes, k tasks are new (``--new``,
default 10 and 1); each repetition builds a fresh ``AssignmentProblem`` from the raw matrices the way the policy of the code
under test does every round (``policy_problem``; nothing cached carries over), then runs
``partial_assign``: the total is what a round with nothing held costs after the gather, minus the
policy's own ``reach_bound`` call, whose work ``partial_assign`` does anyway and shares through the cache. With
``--baseline DIR`` (a checkout of other code) the same instances are timed with that code too, in
subprocesses interleaved with this code's, and printed side by side.

    python scripts/bench_assignment.py --partial --baseline /tmp/base
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from tsotan_dist.assignment import AssignmentProblem, evaluate, greedy_assign, partial_assign, solve
from tsotan_dist.assignment.mip import mip_bisection
from tsotan_dist.assignment.routing import routing_routes
from tsotan_dist.costs import complete_matrix
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph

ROBOTS = 6


def instance(family: str, n_tasks: int, seed: int, n_robots: int = ROBOTS):
    """(problem, seconds of cost generation per robot) for one paper-like instance."""
    grid = generate(family, 50, 50, seed=seed, obstacle_density=0.2)
    rng = np.random.default_rng(1000 + seed)
    free = grid.free_cells()
    picks = rng.choice(len(free), size=n_robots + n_tasks, replace=False)
    cells = [tuple(int(v) for v in free[i]) for i in picks]
    starts, tasks = cells[:n_robots], cells[n_robots:]
    matrices, per_robot = [], []
    for start in starts:
        graph = RobotGraph(grid)   # a fresh graph per robot: no cached fields, like a robot process
        began = time.perf_counter()
        matrices.append(complete_matrix(graph, start, tasks))
        per_robot.append(time.perf_counter() - began)
    return AssignmentProblem(tuple(matrices)), per_robot


def fleet_instance(n_robots: int, n_tasks: int, side: int, seed: int) -> AssignmentProblem:
    """A fleet-scale instance: random 20 % map, distinct random free cells, one graph for all robots."""
    grid = generate("random", side, side, seed=seed, obstacle_density=0.2)
    rng = np.random.default_rng(1000 + seed)
    free = grid.free_cells()
    picks = rng.choice(len(free), size=n_robots + n_tasks, replace=False)
    cells = [tuple(int(v) for v in free[i]) for i in picks]
    graph = RobotGraph(grid)     # shared: every robot's matrix reads the same cached distance fields
    return AssignmentProblem(tuple(complete_matrix(graph, s, cells[n_robots:]) for s in cells[:n_robots]))


def plain_pyvrp_bisection(problem: AssignmentProblem, budget: float, seed: int = 1) -> float:
    """The engine alone: PyVRP on one matrix (robot starts, a shared free end, the tasks; every robot may
    leave only its own start), a first solve without a cap (15 % of the budget), then bisection on every
    vehicle's ``max_distance`` between 0 and the best makespan, no warm start, equal probes. Valid for
    the ladder's instances, where every robot has the same task-to-task costs. Returns the best makespan."""
    import pyvrp
    from pyvrp import Client, Depot, Location, ProblemData, VehicleType
    from pyvrp.stop import MaxRuntime
    began = time.perf_counter()
    n, m = problem.n_robots, problem.n_tasks
    size, huge = n + 1 + m, 10**9
    matrix = np.full((size, size), huge, dtype=np.int64)
    block = problem.costs[0][1:, 1:]
    matrix[n + 1:, n + 1:] = np.where(np.isfinite(block), block, huge).astype(np.int64)
    for i in range(n):
        row = problem.costs[i][0, 1:]
        matrix[i, n + 1:] = np.where(np.isfinite(row), row, huge).astype(np.int64)
    matrix[:, n] = 0
    np.fill_diagonal(matrix, 0)

    def data(cap):
        limit = {} if cap is None else {"max_distance": int(cap)}
        types = [VehicleType(1, start_depot=i, end_depot=n, **limit) for i in range(n)]
        return ProblemData([Location(0, 0) for _ in range(size)], [Client(n + 1 + k) for k in range(m)],
                           [Depot(i) for i in range(n + 1)], types, [matrix], [np.zeros_like(matrix)])

    def makespan(solution) -> float:
        return max((route.distance() for route in solution.routes()), default=0)

    first = pyvrp.solve(data(None), stop=MaxRuntime(0.15 * budget), seed=seed, display=False).best
    best, low = makespan(first), 0
    while low < best - 1 and time.perf_counter() - began < budget - 0.02:
        cap = (low + best) // 2
        seconds = min(0.85 * budget / 8, budget - (time.perf_counter() - began))
        found = pyvrp.solve(data(cap), stop=MaxRuntime(max(0.01, seconds)), seed=seed, display=False).best
        if found.is_feasible():
            best = min(best, makespan(found))
        else:
            low = cap
    return float(best)


def ladder(args, command: str) -> str:
    if args.mus_given or args.no_routing:
        return ladder_by_mu(args, command)
    rows = []
    for spec in args.ladder_sizes:
        n, m, side = (int(v) for v in spec.split("x"))
        for seed in range(args.seeds):
            problem = fleet_instance(n, m, side, seed)
            began = time.perf_counter()
            greedy = greedy_assign(problem)
            greedy_s = time.perf_counter() - began
            for budget in args.budgets:
                began = time.perf_counter()
                ours = solve(problem, mu=1.0, time_limit_s=budget)
                ours_s = time.perf_counter() - began
                began = time.perf_counter()
                routes = routing_routes(problem, budget, solution_limit=None,
                                        first_solution="PARALLEL_CHEAPEST_INSERTION")
                routing_s = time.perf_counter() - began
                routing = evaluate(problem, routes)[0] if routes is not None else float("inf")
                rows.append(dict(size=f"{n} × {m}", side=side, seed=seed, budget=budget, ours=ours.makespan,
                                 bound=ours.lower_bound, reach=ours.stats.get("reach_bound", np.nan),
                                 ours_s=ours_s, routing=routing, routing_s=routing_s, greedy=greedy.makespan,
                                 greedy_s=greedy_s))
                print(f"{n}x{m} seed={seed} budget={budget:g}s: ours {ours.makespan:g} (bound {ours.lower_bound:g}, "
                      f"{ours_s:.2f}s) routing {routing:g} ({routing_s:.2f}s) greedy {greedy.makespan:g}",
                      file=sys.stderr, flush=True)
    return render_ladder(rows, command)


def ladder_by_mu(args, command: str) -> str:
    """Each budget: ``solve`` at every μ and the plain PyVRP bisection, on the same instance."""
    rows = []
    for spec in args.ladder_sizes:
        n, m, side = (int(v) for v in spec.split("x"))
        for seed in range(args.seeds):
            problem = fleet_instance(n, m, side, seed)
            for budget in args.budgets:
                row = dict(size=f"{n} × {m}", seed=seed, budget=budget)
                for mu in args.mus:
                    began = time.perf_counter()
                    result = solve(problem, mu=mu, time_limit_s=budget)
                    row[mu] = (result.makespan, time.perf_counter() - began, result.lower_bound)
                began = time.perf_counter()
                row["pyvrp"] = (plain_pyvrp_bisection(problem, budget), time.perf_counter() - began)
                rows.append(row)
                print(f"{n}x{m} seed={seed} budget={budget:g}s: " + ", ".join(
                    f"mu={mu:g} {row[mu][0]:g} ({row[mu][1]:.2f}s)" for mu in args.mus) +
                    f", plain pyvrp {row['pyvrp'][0]:g} ({row['pyvrp'][1]:.2f}s); load {os.getloadavg()[0]:.1f}",
                    file=sys.stderr, flush=True)
    mus = args.mus
    lines = [f"Command: `{command}`", "",
             "| N × M | budget | seed | " + " | ".join(f"μ = {mu:g}: makespan (wall s)" for mu in mus) +
             " | plain PyVRP bisection (wall s) | " + " | ".join(f"μ = {mu:g} / PyVRP" for mu in mus) +
             " | " + " | ".join(f"μ = {mu:g} / μ = {mus[0]:g}" for mu in mus[1:]) + " | proven bound |",
             "|" + "---|" * (4 + 2 * len(mus) + len(mus) - 1 + 1)]
    for row in rows:
        cells = [row["size"], f"{row['budget']:g} s", str(row["seed"])]
        cells += [f"{row[mu][0]:g} ({row[mu][1]:.2f})" for mu in mus]
        cells.append(f"{row['pyvrp'][0]:g} ({row['pyvrp'][1]:.2f})")
        cells += [f"{row[mu][0] / row['pyvrp'][0]:.3g}" for mu in mus]
        cells += [f"{row[mu][0] / row[mus[0]][0]:.3g}" for mu in mus[1:]]
        cells.append(f"{max(row[mu][2] for mu in mus):g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render_ladder(rows, command) -> str:
    def med(values, fmt="{:.3g}"):
        return fmt.format(statistics.median(values))

    lines = [f"Command: `{command}`", "",
             "| N × M (map) | budget | ours: makespan per seed | proven bound per seed (reach) | gap median (max) "
             "| wall s median (max) | OR-Tools routing: makespan per seed | wall s median (max) "
             "| greedy per seed | ours / routing median (max) | ours / greedy median (max) | over 1.05 S + 50 ms |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    keys = sorted({(r["size"], r["side"], r["budget"]) for r in rows}, key=lambda k: (int(k[0].split()[0]), k[2]))
    for size, side, budget in keys:
        group = [r for r in rows if (r["size"], r["side"], r["budget"]) == (size, side, budget)]
        gaps = [r["ours"] / r["bound"] for r in group]
        vs_routing = [r["ours"] / r["routing"] for r in group]
        vs_greedy = [r["ours"] / r["greedy"] for r in group]
        over = sum(r["ours_s"] > 1.05 * budget + 0.05 for r in group)
        join = lambda key: " / ".join(f"{r[key]:g}" for r in group)
        lines.append(
            f"| {size} ({side}×{side}) | {budget:g} s | {join('ours')} | {join('bound')} ({join('reach')}) "
            f"| {med(gaps)} ({max(gaps):.3g}) | {med([r['ours_s'] for r in group], '{:.2f}')} "
            f"({max(r['ours_s'] for r in group):.2f}) | {join('routing')} "
            f"| {med([r['routing_s'] for r in group], '{:.2f}')} ({max(r['routing_s'] for r in group):.2f}) "
            f"| {join('greedy')} | {med(vs_routing)} ({max(vs_routing):.3g}) | {med(vs_greedy)} "
            f"({max(vs_greedy):.3g}) | {over}/{len(group)} |")
    return "\n".join(lines) + "\n"


def policy_problem(raw: list[np.ndarray]) -> AssignmentProblem:
    """The problem as the policy of the code under test builds it from gathered matrices when no task is
    held: read-only views where the code has them (assignment.read_only), else np.ix_ copies."""
    try:
        from tsotan_dist.assignment import read_only
    except ImportError:
        index = np.arange(raw[0].shape[0])
        return AssignmentProblem(tuple(m[np.ix_(index, index)] for m in raw))
    return AssignmentProblem(tuple(read_only(m) for m in raw))


def partial_timings(spec: str, seeds: int, news: list[int], reps: int) -> list[dict]:
    """This process's code: per (seed, new tasks), the build and ``partial_assign`` times of every repetition."""
    n, m, side = (int(v) for v in spec.split("x"))
    rows = []
    for seed in range(seeds):
        full = fleet_instance(n, m, side, seed)
        raw = [np.array(c) for c in full.costs]       # writable copies, like matrices fresh from the robots
        for new in news:
            earlier = AssignmentProblem(tuple(c[:m - new + 1, :m - new + 1] for c in raw))
            previous = greedy_assign(earlier).routes
            build, total = [], []
            for _ in range(reps):
                began = time.perf_counter()
                problem = policy_problem(raw)
                built = time.perf_counter()
                result = partial_assign(problem, previous, mu=1.0, time_limit_s=10.0)
                ended = time.perf_counter()
                build.append(built - began)
                total.append(ended - began)
            rows.append(dict(seed=seed, new=new, build=build, total=total, makespan=result.makespan,
                             bound=result.lower_bound))
    return rows


def partial_bench(args, command: str) -> str:
    """Interleaved rounds of this code and (if given) the baseline's, each in its own subprocess."""
    codes = {"this": os.path.dirname(os.path.dirname(os.path.abspath(__file__)))}
    if args.baseline:
        codes = {"baseline": os.path.abspath(args.baseline), **codes}
    runs: dict[str, list[dict]] = {name: [] for name in codes}
    for round_ in range(args.rounds):
        for name, root in codes.items():
            env = dict(os.environ, PYTHONPATH=root)
            out = subprocess.run([sys.executable, os.path.abspath(__file__), "--partial-worker",
                                  "--partial-size", args.partial_size, "--seeds", str(args.seeds),
                                  "--reps", str(args.reps), "--new", *map(str, args.new)],
                                 env=env, check=True, capture_output=True, text=True).stdout
            runs[name].extend(json.loads(out))
            print(f"round {round_ + 1}/{args.rounds}: {name} done", file=sys.stderr, flush=True)
    n, m, side = args.partial_size.split("x")
    header = " | ".join(f"{name}: total ms median (min) | {name}: of it, build | {name}: makespan / bound"
                        for name in codes)
    lines = [f"Command: `{command}`", "",
             f"Partial reassignment, {n} robots × {m} open tasks ({side}×{side} random 20 %), "
             f"{args.rounds} × {args.reps} repetitions each (a fresh problem each time, built as the policy does):", "",
             f"| seed | new tasks | {header} |", "|---|---|" + "---|---|---|" * len(codes)]
    for seed in range(args.seeds):
        for new in args.new:
            cells = []
            for name in codes:
                group = [r for r in runs[name] if r["seed"] == seed and r["new"] == new]
                total = [1000 * v for r in group for v in r["total"]]
                build = [1000 * v for r in group for v in r["build"]]
                cells.append(f"{statistics.median(total):.1f} ({min(total):.1f}) | {statistics.median(build):.1f} "
                             f"| {group[0]['makespan']:g} / {group[0]['bound']:g}")
            lines.append(f"| {seed} | {new} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--maps", nargs="+", default=["random", "office", "forest"])
    parser.add_argument("--sizes", nargs="+", type=int, default=[10, 20, 30, 40])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--mus", nargs="+", type=float, default=None,
                        help="μ values (default 1 1.05 1.5; with --ladder: solve at each, beside plain PyVRP)")
    parser.add_argument("--no-routing", action="store_true", help="--ladder: leave OR-Tools routing out")
    parser.add_argument("--oracles", nargs="+", default=["minmax", "bisection"])
    parser.add_argument("--time-limit", type=float, default=30.0, help="per solve, seconds")
    parser.add_argument("--mip-time-limit", type=float, default=30.0, help="per MILP bisection, seconds")
    parser.add_argument("--mip-sizes", nargs="+", type=int, default=[10, 20], help="M values the MILP runs on")
    parser.add_argument("--mip-mus", nargs="+", type=float, default=[1.0, 1.5])
    parser.add_argument("--no-mip", action="store_true")
    parser.add_argument("--quick", action="store_true", help="random map, M in {10, 20}, 2 seeds, 10 s limits")
    parser.add_argument("--out", help="also write the markdown to this file")
    parser.add_argument("--ladder", action="store_true", help="the fleet-scale ladder instead (module docstring)")
    parser.add_argument("--ladder-sizes", nargs="+", default=["20x100x64", "50x200x128", "100x400x128"],
                        help="robots x tasks x map side")
    parser.add_argument("--budgets", nargs="+", type=float, default=[1.0, 10.0], help="ladder budgets, seconds")
    parser.add_argument("--partial", action="store_true", help="time partial reassignment at scale (docstring)")
    parser.add_argument("--partial-size", default="50x300x128", help="robots x open tasks x map side")
    parser.add_argument("--new", nargs="+", type=int, default=[10, 1], help="new tasks per partial reassignment")
    parser.add_argument("--reps", type=int, default=7, help="partial reassignments per instance and round")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds per code")
    parser.add_argument("--baseline", help="a checkout of other code, timed side by side (--partial)")
    parser.add_argument("--partial-worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    args.mus_given = args.mus is not None
    args.mus = args.mus or [1.0, 1.05, 1.5]
    if args.partial_worker:
        print(json.dumps(partial_timings(args.partial_size, args.seeds, args.new, args.reps)))
        return 0
    if args.quick:
        args.maps, args.sizes, args.seeds = ["random"], [10, 20], 2
        args.time_limit = min(args.time_limit, 10.0)
        args.mip_time_limit = min(args.mip_time_limit, 10.0)
        args.mip_sizes = [10]
    command = "python scripts/bench_assignment.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.ladder:
        return _emit(ladder(args, command), args.out)
    if args.partial:
        return _emit(partial_bench(args, command), args.out)
    rows, costgen = [], {}
    for family in args.maps:
        for m in args.sizes:
            for seed in range(args.seeds):
                problem, per_robot = instance(family, m, seed)
                costgen.setdefault((family, m), []).extend(per_robot)
                greedy = greedy_assign(problem)
                runs = [(oracle, mu) for mu in args.mus for oracle in args.oracles]
                if not args.no_mip and m in args.mip_sizes:
                    runs += [("mip", mu) for mu in args.mip_mus]
                for oracle, mu in runs:
                    if oracle == "mip":
                        result = mip_bisection(problem, mu=mu, time_limit_s=args.mip_time_limit)
                    else:
                        result = solve(problem, mu=mu, time_limit_s=args.time_limit, oracle=oracle)
                    within = result.makespan <= mu * result.lower_bound + 1e-9
                    rows.append(dict(family=family, m=m, seed=seed, oracle=oracle, mu=mu, time=result.runtime_s,
                                     gap=result.gap, within=within, makespan=result.makespan,
                                     greedy=greedy.makespan, reach=result.stats.get("reach_bound", np.nan),
                                     lp=result.stats.get("lp_bound", np.nan), bound=result.lower_bound))
                    print(f"{family} M={m} seed={seed} {oracle} mu={mu}: {result.runtime_s:.2f}s makespan "
                          f"{result.makespan:g} bound {result.lower_bound:g} greedy {greedy.makespan:g}"
                          f"{'' if within else '  (not within mu)'}", file=sys.stderr, flush=True)
    return _emit(render(rows, costgen, command), args.out)


def _emit(text: str, out: str | None) -> int:
    text += f"\nLoad average at the end (1, 5, 15 min): {', '.join(f'{v:.1f}' for v in os.getloadavg())} " \
            f"on {os.cpu_count()} cores.\n"
    print(text)
    if out:
        with open(out, "w") as handle:
            handle.write(text)
    return 0


def render(rows, costgen, command) -> str:
    lines = [f"Command: `{command}`", "",
             "| map | M | oracle | μ | solve time median (max) s | within μ | proven gap median (max) "
             "| makespan / greedy median | bound / makespan median |",
             "|---|---|---|---|---|---|---|---|---|"]
    keys = sorted({(r["family"], r["m"], r["oracle"], r["mu"]) for r in rows},
                  key=lambda k: (k[0], k[1], k[3], k[2]))
    for family, m, oracle, mu in keys:
        group = [r for r in rows if (r["family"], r["m"], r["oracle"], r["mu"]) == (family, m, oracle, mu)]
        times = [r["time"] for r in group]
        gaps = [r["gap"] for r in group]
        ratio = [r["makespan"] / r["greedy"] for r in group if r["greedy"]]
        tight = [r["bound"] / r["makespan"] for r in group if r["makespan"]]
        lines.append(f"| {family} | {m} | {oracle} | {mu:g} | {statistics.median(times):.2f} ({max(times):.2f}) "
                     f"| {sum(r['within'] for r in group)}/{len(group)} "
                     f"| {100 * statistics.median(gaps):.1f} % ({100 * max(gaps):.1f} %) "
                     f"| {statistics.median(ratio):.3f} | {statistics.median(tight):.3f} |")
    lines += ["", "Cost generation (complete matrix, fresh graph per robot):", "",
              "| map | M | per robot median (max) ms |", "|---|---|---|"]
    for (family, m), times in sorted(costgen.items()):
        lines.append(f"| {family} | {m} | {1000 * statistics.median(times):.1f} ({1000 * max(times):.1f}) |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
