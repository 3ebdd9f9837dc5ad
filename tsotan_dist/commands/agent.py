"""``tsotan agent``: run one robot agent process (see `agents.robot`).

The map is handed over as a MovingAI ``.map`` path (``--map``) or as a
generator spec (``--generator random --width 50 --height 50 --density 0.2
--map-seed 1``): a generated map is the same on every machine for the same
spec, so a launcher need not ship files.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging

from ..cli import UserError
from ..keys import KeyNameError, check_chunk
from ..transport.session_args import add_session_arguments, endpoints, session_options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", required=True, help="mission name (the key prefix tsotan/<mission>/)")
    parser.add_argument("--id", required=True, help="robot id (letters, digits, '-', '_')")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--map", metavar="FILE", help="a MovingAI .map file")
    # generators.FAMILIES, spelled out: the CLI builds every parser without importing numpy.
    source.add_argument("--generator", choices=("office", "forest", "random", "warehouse"),
                        help="generate the map instead")
    parser.add_argument("--width", type=int, default=50, help="generated map width (default 50)")
    parser.add_argument("--height", type=int, default=50, help="generated map height (default 50)")
    parser.add_argument("--density", type=float, default=0.2, help="obstacle density, random maps (default 0.2)")
    parser.add_argument("--map-seed", type=int, default=0, help="generator seed (default 0)")
    parser.add_argument("--start", type=int, nargs=2, required=True, metavar=("X", "Y"), help="start cell")
    parser.add_argument("--radius", type=float, default=0.3, help="robot radius in cells (default 0.3)")
    parser.add_argument("--speed", type=int, default=1, help="moves per timestep (default 1)")
    parser.add_argument("--connectivity", type=int, default=4, choices=(4, 8),
                        help="moves per cell: 4 (straight) or 8 (also diagonal) (default 4)")
    parser.add_argument("--terrain", default="", help="extra terrain letters the robot may enter, e.g. SW")
    parser.add_argument("--credentials", metavar="ROBOT.json",
                        help="this robot's credential file (robot-<id>.json, written by tsotan credentials or "
                             "tsotan launch; it holds this robot's secret alone): log in to the hub as robot-<id>")
    parser.add_argument("--instance", help="the mission run to serve (printed by the coordinator); "
                        "default: the first run that sends this robot a plan or a tick")
    parser.add_argument("--no-prefetch", action="store_true",
                        help="compute every field inside the cost gather (default: the fields of tasks "
                             "announced on tasks/events, and of new tasks an answer did without, while idle)")
    driver = parser.add_argument_group("driver (how the robot moves; tsotan launch sets these from [execution])")
    driver.add_argument("--driver", default="perfect", choices=("perfect", "delayed"),
                        help="perfect: where it is told; delayed: seeded random delays (default perfect)")
    driver.add_argument("--delay-probability", type=float, default=0.0, help="per tick, the chance a delay starts")
    driver.add_argument("--delay-ticks", type=int, nargs=2, default=(1, 5), metavar=("MIN", "MAX"),
                        help="a delay's length in ticks (default 1 5)")
    driver.add_argument("--delay-model", default="bernoulli", choices=("bernoulli", "poisson"),
                        help="how delays start: a Bernoulli chance per tick or a Poisson process (default bernoulli)")
    driver.add_argument("--delay-seed", type=int, default=0, help="the mission's delay seed (default 0)")
    driver.add_argument("--team-size", type=int, default=1, help="the mission's number of robots (default 1)")
    driver.add_argument("--team-index", type=int, default=0,
                        help="this robot's place in the mission's robot order, from 0 (default 0)")
    parser.add_argument("--log-level", default="warning", choices=("debug", "info", "warning", "error"),
                        help="what the agent logs on stderr (default warning)")
    add_session_arguments(parser, connect_timeout_ms=2000)


def load_grid(args: argparse.Namespace):
    from ..generators import generate
    from ..maps import MapError, read_map
    try:
        if args.map:
            return read_map(args.map)
        return generate(args.generator, args.width, args.height, args.map_seed, args.density)
    except (OSError, MapError, ValueError) as error:
        raise UserError(str(error)) from None


def run(args: argparse.Namespace) -> int:
    from agents.robot import run_agent
    from ..transport.diagnosis import HubError

    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    config = agent_config(args)
    try:
        return asyncio.run(run_agent(config))
    except (ValueError, HubError) as error:
        raise UserError(str(error)) from None


def agent_config(args: argparse.Namespace, grids: dict | None = None):
    """The `agents.robot.AgentConfig` that the parsed `args` describe (a one-line `UserError` if they
    cannot). ``grids``: maps already loaded, by their arguments (a robot host's agents share one map
    file's grid; each builds its own graph on it)."""
    from agents.robot import AgentConfig
    from ..config import ConfigError, ExecutionConfig
    from ..graphs import RobotSpec

    try:
        check_chunk(args.mission, "--mission")
        spec = RobotSpec(check_chunk(args.id, "--id"), tuple(args.start), args.radius, args.speed,
                         args.connectivity, frozenset(args.terrain))
        instance = None if args.instance is None else check_chunk(args.instance, "--instance")
        execution = ExecutionConfig(driver=args.driver, delay_probability=args.delay_probability,
                                    delay_ticks=tuple(args.delay_ticks), delay_model=args.delay_model,
                                    seed=args.delay_seed)
        if not 0 <= args.team_index < args.team_size:
            raise ValueError(f"--team-index {args.team_index} is outside a team of --team-size {args.team_size}")
    except (KeyNameError, ConfigError, ValueError) as error:
        raise UserError(str(error)) from None
    source = (args.map, args.generator, args.width, args.height, args.density, args.map_seed)
    grid = grids.get(source) if grids is not None else None
    if grid is None:
        grid = load_grid(args)
        if grids is not None:
            grids[source] = grid
    try:
        options = session_options(args)
        if args.credentials:
            from ..transport.access import robot_user
            options = dataclasses.replace(options, credentials=args.credentials, user=robot_user(spec.id))
        return AgentConfig(args.mission, spec, grid, endpoints(args), options, instance,
                           prefetch_fields=not args.no_prefetch, execution=execution,
                           team_size=args.team_size, team_index=args.team_index)
    except ValueError as error:
        raise UserError(str(error)) from None
