#!/usr/bin/env python3
"""Reproduce the paper's experiments: Fig. 4 (three maps x queued-task counts x three methods)
and the Fig. 5 ablation (gamma in {1, 1.5, 5} on the random map).

The default grid is the paper's (Section V): 6 robots, 10 initial tasks, 4, 8, 12, 16 and 20
queued tasks released with probability 0.25 per timestep, on office, forest and random 50x50
maps, gamma = 1.5, so that our table reads beside theirs. --extended runs 10, 20, 30 and 40
queued tasks instead (longer missions, where every method's makespan is set by the last
release). --full runs the paper's 50 simulations per point (default 10).

Writes a CSV of every simulation, PNG plots like the paper's panels and a markdown table
with the paper's reported figures beside ours, ratios included.

    python scripts/reproduce_paper.py --out docs/paper
    python scripts/reproduce_paper.py --full --out results/paper-full
    python scripts/reproduce_paper.py --extended --out docs/paper/extended
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing
import statistics
import sys
import time
from pathlib import Path

METHODS = ("tsotan", "complete", "greedy")
MAPS = ("office", "forest", "random")
GAMMAS = (1.0, 1.5, 5.0)
PAPER_QUEUED = (4, 8, 12, 16, 20)
EXTENDED_QUEUED = (10, 20, 30, 40)
# What the paper reports in its text (Thorne & Lopez, section VI), over all maps and queued counts:
# mean makespan, mean computation per mission after the initial solve, timeouts at 600 s per map.
PAPER_MAKESPAN = {"tsotan": 93.09, "complete": 90.56, "greedy": 123.33}
PAPER_RUNTIME_S = {"tsotan": 33.39, "complete": 115.41, "greedy": 0.74}
PAPER_TIMEOUTS = {"tsotan": "office 2 %, forest 3 %, random 2.5 %", "complete": "12 %, 22 %, 22.5 %", "greedy": "none"}
# Fig. 5 (random 50x50, 25 simulations per queued count): mean makespan and computation per gamma.
PAPER_GAMMA = {1.0: (98.7, 91.32), 1.5: (100.48, 44.55), 5.0: (107.95, 12.48)}


def mission_spec(family: str, queued: int, method: str, gamma: float, cutoff_s: float, solve_limit_s: float):
    from tsotan_dist.config import spec_from_dict

    return spec_from_dict({
        "map": {"generator": family, "width": 50, "height": 50, "obstacle_density": 0.2, "seed": 1},
        "robots": {"count": 6, "radius": 0.3, "speed": 1},
        "tasks": {"initial": 10, "queued": queued, "probability": 0.25},
        "mission": {"name": f"paper-{family}"},
        "tsotan": {"method": method, "gamma": gamma, "mu": 1.0, "execution_horizon": 5, "planning_window": 10,
                   "time_limit_s": cutoff_s, "solve_time_limit_s": solve_limit_s},
    })


def run_one(job: dict) -> dict:
    from tsotan_dist.runner import mission_result
    from tsotan_dist.simulator import simulate

    spec = mission_spec(job["map"], job["queued"], job["method"], job["gamma"], job["cutoff_s"], job["solve_limit_s"])
    start = time.perf_counter()
    result = mission_result(simulate(spec, job["seed"]))
    statuses = [task["status"] for task in result["tasks"]]
    return {**job, "makespan": result["makespan"], "runtime_s": result["runtime_s"],
            "initial_runtime_s": result["initial_runtime_s"], "partial": result["reassignments"]["partial"],
            "complete": result["reassignments"]["complete"], "deadlocks": result["deadlocks"],
            "done": statuses.count("completed"), "tasks": len(statuses), "completed": result["completed"],
            "timed_out": not result["completed"], "wall_s": round(time.perf_counter() - start, 3)}


def jobs_for(args) -> list[dict]:
    jobs = []
    common = {"cutoff_s": args.cutoff, "solve_limit_s": args.solve_time_limit}
    for family in args.maps:
        for queued in args.queued:
            for method in METHODS:
                for sim in range(args.sims):
                    jobs.append({"experiment": "fig4", "map": family, "queued": queued, "method": method,
                                 "gamma": 1.5, "sim": sim, "seed": 1000 * queued + sim, **common})
    for gamma in GAMMAS:
        for queued in args.queued:
            for sim in range(args.sims):
                jobs.append({"experiment": "fig5", "map": "random", "queued": queued, "method": "tsotan",
                             "gamma": gamma, "sim": sim, "seed": 1000 * queued + sim, **common})
    return jobs


def progress(done: int, total: int, started: float, row: dict) -> None:
    elapsed = time.perf_counter() - started
    eta = elapsed / done * (total - done)
    width = 30
    bar = "#" * (width * done // total) + "-" * (width - width * done // total)
    print(f"\r[{bar}] {done}/{total}  {elapsed:6.0f}s elapsed, ~{eta:5.0f}s left  "
          f"({row['experiment']} {row['map']} q={row['queued']} {row['method']} g={row['gamma']}: "
          f"makespan {row['makespan']}, {row['runtime_s']:.2f}s)   ", end="", file=sys.stderr, flush=True)


def mean(rows, key):
    values = [float(r[key]) for r in rows]
    return statistics.fmean(values) if values else float("nan")


def write_plots(rows: list[dict], out: Path, queued: list[int]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    fig4 = [r for r in rows if r["experiment"] == "fig4"]
    for key, label in (("makespan", "makespan (timesteps)"), ("runtime_s", "computation time (s)")):
        maps = sorted({r["map"] for r in fig4}, key=MAPS.index)
        fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.4), squeeze=False)
        for ax, family in zip(axes[0], maps):
            for method in METHODS:
                ys = [mean([r for r in fig4 if r["map"] == family and r["method"] == method and r["queued"] == q], key)
                      for q in queued]
                ax.plot(queued, ys, marker="o", label=method)
            ax.set_title(f"{family} 50x50")
            ax.set_xlabel("queued tasks")
            ax.set_ylabel(label)
            if key == "runtime_s":
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
        axes[0][0].legend()
        fig.tight_layout()
        path = out / f"fig4-{'makespan' if key == 'makespan' else 'runtime'}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    fig5 = [r for r in rows if r["experiment"] == "fig5"]
    if fig5:
        fig, axes = plt.subplots(1, 2, figsize=(8.4, 3.4))
        for gamma in GAMMAS:
            for ax, key in zip(axes, ("makespan", "runtime_s")):
                ys = [mean([r for r in fig5 if r["gamma"] == gamma and r["queued"] == q], key) for q in queued]
                ax.plot(queued, ys, marker="o", label=f"gamma = {gamma:g}")
        axes[0].set_ylabel("makespan (timesteps)")
        axes[1].set_ylabel("computation time (s)")
        for ax in axes:
            ax.set_xlabel("queued tasks")
            ax.grid(alpha=0.3)
        axes[0].legend()
        axes[0].set_title("random 50x50: makespan")
        axes[1].set_title("random 50x50: computation time")
        fig.tight_layout()
        path = out / "fig5-gamma.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def paper_comparison(fig4: list[dict], fig5: list[dict]) -> list[str]:
    """The paper's reported figures beside ours, with the two ratios that compare methods."""
    ours = {m: (mean([r for r in fig4 if r["method"] == m], "makespan"),
                mean([r for r in fig4 if r["method"] == m], "runtime_s"),
                sum(1 for r in fig4 if r["method"] == m and r["timed_out"]),
                sum(1 for r in fig4 if r["method"] == m)) for m in METHODS}
    lines = ["", "## Beside the paper (all maps and queued counts)", "",
             "| method | makespan: paper | makespan: ours | computation per mission (s): paper | ours | "
             "timeouts: paper | ours |", "|---|---|---|---|---|---|---|"]
    for method in METHODS:
        makespan, runtime, timeouts, count = ours[method]
        lines.append(f"| {method} | {PAPER_MAKESPAN[method]:.2f} | {makespan:.2f} | {PAPER_RUNTIME_S[method]:.2f} | "
                     f"{runtime:.3f} | {PAPER_TIMEOUTS[method]} | {timeouts}/{count} |")
    lines += ["", "| ratio | paper | ours |", "|---|---|---|"]
    for label, top, bottom in (("TSOTAN / complete makespan", "tsotan", "complete"),
                               ("greedy / TSOTAN makespan", "greedy", "tsotan"),
                               ("TSOTAN / complete computation", "tsotan", "complete")):
        paper = (PAPER_RUNTIME_S if "computation" in label else PAPER_MAKESPAN)
        index = 1 if "computation" in label else 0
        lines.append(f"| {label} | {paper[top] / paper[bottom]:.3f} | {ours[top][index] / ours[bottom][index]:.3f} |")
    if fig5:
        lines += ["", "| gamma (random 50x50) | makespan: paper | ours | computation (s): paper | ours |",
                  "|---|---|---|---|---|"]
        for gamma in GAMMAS:
            cell = [r for r in fig5 if r["gamma"] == gamma]
            paper_makespan, paper_runtime = PAPER_GAMMA[gamma]
            lines.append(f"| {gamma:g} | {paper_makespan:.2f} | {mean(cell, 'makespan'):.2f} | "
                         f"{paper_runtime:.2f} | {mean(cell, 'runtime_s'):.3f} |")
    return lines


def write_table(rows: list[dict], out: Path, args, wall_s: float) -> Path:
    fig4 = [r for r in rows if r["experiment"] == "fig4"]
    lines = [f"# Paper reproduction ({args.sims} simulations per point, cutoff {args.cutoff:g} s)", "",
             f"Command: `python scripts/reproduce_paper.py {' '.join(sys.argv[1:])}` — wall time {wall_s:.0f} s.", "",
             "## Fig. 4: mean makespan and computation time per mission", "",
             "| map | queued | method | makespan | runtime (s) | max runtime (s) | partial | complete | timeouts |",
             "|---|---|---|---|---|---|---|---|---|"]
    for family in args.maps:
        for queued in args.queued:
            for method in METHODS:
                cell = [r for r in fig4 if r["map"] == family and r["queued"] == queued and r["method"] == method]
                if not cell:
                    continue
                lines.append(f"| {family} | {queued} | {method} | {mean(cell, 'makespan'):.1f} | "
                             f"{mean(cell, 'runtime_s'):.3f} | {max(float(r['runtime_s']) for r in cell):.3f} | "
                             f"{mean(cell, 'partial'):.1f} | {mean(cell, 'complete'):.1f} | "
                             f"{sum(1 for r in cell if r['timed_out'])} |")
    lines += paper_comparison(fig4, [r for r in rows if r["experiment"] == "fig5"])
    lines += ["", "## Overall (all maps and queued counts)", "",
              "| method | mean makespan | vs TSOTAN | mean runtime (s) | vs complete | paper's mean runtime (s) | timeouts |",
              "|---|---|---|---|---|---|---|"]
    overall = {m: [r for r in fig4 if r["method"] == m] for m in METHODS}
    base_makespan = mean(overall["tsotan"], "makespan")
    base_runtime = mean(overall["complete"], "runtime_s")
    for method in METHODS:
        cell = overall[method]
        paper = PAPER_RUNTIME_S.get(method)
        lines.append(f"| {method} | {mean(cell, 'makespan'):.2f} | {mean(cell, 'makespan') / base_makespan:.3f} | "
                     f"{mean(cell, 'runtime_s'):.3f} | {mean(cell, 'runtime_s') / base_runtime:.3f} | "
                     f"{'' if paper is None else f'{paper:.2f}'} | {sum(1 for r in cell if r['timed_out'])} |")
    fig5 = [r for r in rows if r["experiment"] == "fig5"]
    if fig5:
        lines += ["", "## Fig. 5: gamma ablation on random 50x50 (TSOTAN)", "",
                  "| gamma | mean makespan | mean runtime (s) | partial | complete |", "|---|---|---|---|---|"]
        for gamma in GAMMAS:
            cell = [r for r in fig5 if r["gamma"] == gamma]
            lines.append(f"| {gamma:g} | {mean(cell, 'makespan'):.2f} | {mean(cell, 'runtime_s'):.3f} | "
                         f"{mean(cell, 'partial'):.1f} | {mean(cell, 'complete'):.1f} |")
    lines += ["", "![makespan](fig4-makespan.png)", "", "![runtime](fig4-runtime.png)", "", "![gamma](fig5-gamma.png)", ""]
    path = out / "README.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder")
    parser.add_argument("--sims", type=int, default=None, help="simulations per point (default 10; --full: 50)")
    parser.add_argument("--queued", type=int, nargs="+", default=None,
                        help=f"queued-task counts (default the paper's {' '.join(map(str, PAPER_QUEUED))})")
    parser.add_argument("--extended", action="store_true",
                        help=f"queued {' '.join(map(str, EXTENDED_QUEUED))} instead of the paper's grid")
    parser.add_argument("--maps", nargs="+", choices=MAPS, default=list(MAPS))
    parser.add_argument("--cutoff", type=float, default=600.0, help="per-mission computation cutoff (s)")
    parser.add_argument("--solve-time-limit", type=float, default=10.0, help="budget of one assignment solve (s)")
    parser.add_argument("--workers", type=int, default=2, help="simulations run in parallel")
    parser.add_argument("--full", action="store_true", help="the paper's 50 simulations per point")
    args = parser.parse_args(argv)
    args.sims = args.sims or (50 if args.full else 10)
    if args.queued and args.extended:
        parser.error("--queued and --extended cannot go together")
    args.queued = args.queued or list(EXTENDED_QUEUED if args.extended else PAPER_QUEUED)
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = jobs_for(args)
    print(f"{len(jobs)} simulations ({args.sims} per point) with {args.workers} workers -> {args.out}", file=sys.stderr)
    started = time.perf_counter()
    rows = []
    context = multiprocessing.get_context("spawn")
    with context.Pool(args.workers) as pool:
        for row in pool.imap_unordered(run_one, jobs):
            rows.append(row)
            progress(len(rows), len(jobs), started, row)
    print(file=sys.stderr)
    rows.sort(key=lambda r: (r["experiment"], r["map"], r["queued"], r["method"], r["gamma"], r["sim"]))
    with open(args.out / "runs.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plots = write_plots(rows, args.out, args.queued)
    table = write_table(rows, args.out, args, time.perf_counter() - started)
    print(table.read_text(encoding="utf-8"))
    print(f"wrote {args.out / 'runs.csv'}, {table}, " + ", ".join(str(p) for p in plots), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
