"""Tiny LoRR instances written to a temporary folder, and the shared 2024 instances when present."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

LORR = Path("/work/shared/benchmarks/lorr-2024")
RANDOM_01 = LORR / "random.domain" / "RANDOM-01.json"
needs_lorr = pytest.mark.skipif(not RANDOM_01.is_file(), reason="the shared LoRR 2024 instances are not on this machine")

TINY_MAP = ["....", ".@..", "....", "..T."]   # 4x4, obstacles at (1,1) and (3,2)


def write_problem(folder: Path, *, rows=TINY_MAP, starts=(0, 3), tasks=((15, 12), (2,), (8, 11, 4)),
                  reveal=1.5, version_line=True, team_size=None, horizon=None, name="TINY") -> Path:
    """A problem JSON with its map, agents and tasks files under ``folder``; returns the JSON's path."""
    domain = folder / "tiny.domain"
    (domain / "maps").mkdir(parents=True, exist_ok=True)
    (domain / "maps" / "tiny.map").write_text(
        f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")
    (domain / "tiny.agents").write_text(f"{len(starts)}\n" + "".join(f"{s}\n" for s in starts))
    header = "# version for LoRR 2024\n" if version_line else ""
    (domain / "tiny.tasks").write_text(header + f"{len(tasks)}\n" + "".join(",".join(map(str, t)) + "\n" for t in tasks))
    problem = domain / f"{name}.json"
    problem.write_text(json.dumps({"mapFile": "maps/tiny.map", "agentFile": "tiny.agents", "taskFile": "tiny.tasks",
                                   "teamSize": len(starts) if team_size is None else team_size,
                                   "numTasksReveal": reveal, "version": "2024 LoRR"}))
    if horizon is not None:
        (folder / "simulation_time.json").write_text(json.dumps({name: horizon}))
    return problem
