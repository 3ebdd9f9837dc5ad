"""``tsotan coordinator [CONFIG]``: the mission's hub and decision maker, for agents on any machine."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cli import UserError
from ..config import ConfigError, MissionSpec, load_config
from ..mission import build_mission
from .simulate import summary_line


def add_mission_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments `tsotan coordinator` and `tsotan launch` share (README, "Commands")."""
    parser.add_argument("config", nargs="?", help="mission config (TOML); default: the built-in mission named `default` "
                        "(configs/default.toml: 4 robots, 32x32 office)")
    parser.add_argument("--seed", type=int, help="mission seed (default: the config's `seed`, else 0)")
    parser.add_argument("--out", type=Path, help="write the result JSON here")
    parser.add_argument("--mission", help="mission name, the Zenoh key prefix tsotan/<mission>/ (default: the config's)")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help="endpoint(s) the hub listens on, e.g. tcp/0.0.0.0:7447 (default tcp/127.0.0.1:7447)")
    parser.add_argument("--zenoh-config", metavar="ZENOH.json5",
                        help="a Zenoh JSON5 config for the hub (TLS, authentication, ...); --listen still applies")
    parser.add_argument("--lease-ms", type=int, default=1000, help="Zenoh lease in ms: a hung robot is seen after about this long (default 1000)")
    parser.add_argument("--credentials", metavar="SECRETS.json",
                        help="the mission's credentials file: authenticate every client and apply the mission's "
                             "access rules (tsotan launch writes one beside the result)")
    parser.add_argument("--instance", help="this mission run's id, as its agents are told (default: a random one; "
                        "--resume keeps the journaled run's)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_mission_arguments(parser)
    parser.add_argument("--agent-wait", type=float, default=60.0, help="seconds to wait for every robot (default 60)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    parser.add_argument("--journal", type=Path, metavar="PATH",
                        help="journal the mission to this SQLite file (default: next to --out as "
                             "NAME.journal.sqlite, else results/<mission>.journal.sqlite)")
    parser.add_argument("--no-journal", action="store_true", help="do not journal (no --resume after a crash)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the mission a killed coordinator left in the journal")
    parser.add_argument("--show-agents", metavar="HOST:PORT",
                        help="print the `tsotan agent` command of every robot, connecting to tcp/HOST:PORT, and exit")


def load_spec(path: str | None) -> MissionSpec:
    try:
        return MissionSpec() if path is None else load_config(path)
    except ConfigError as error:
        raise UserError(str(error)) from None


def agent_map_source(spec: MissionSpec) -> dict:
    """How an agent gets the mission's map: the same file, or the same generator spec."""
    if spec.map.file is not None:
        return {"map_file": str(spec.map_path())}
    return {"generator": {"family": spec.map.generator, "width": spec.map.width, "height": spec.map.height,
                          "obstacle_density": spec.map.obstacle_density, "seed": spec.map.seed}}


def agent_command_lines(spec: MissionSpec, setup, connect: str, instance: str | None = None,
                        credentials: str | None = None) -> list[str]:
    import shlex

    from agents.robot import agent_command

    lines = []
    extra = ["--credentials", credentials] if credentials else []
    for robot in setup.robots:
        command = agent_command(setup.name, robot, [connect], instance=instance, extra=extra,
                                **agent_map_source(spec))
        lines.append(shlex.join(["tsotan", "agent", *command[3:]]))
    return lines


def run(args: argparse.Namespace) -> int:
    from coordinator.service import StopSignals
    # From the first moment: a SIGTERM while the mission is built still ends with its (empty) result.
    with StopSignals() as stops:
        return _run(args, stops)


def _run(args: argparse.Namespace, stops) -> int:
    from coordinator.journal import default_journal_path
    from coordinator.service import CoordinatorError, CoordinatorOptions, run_coordinator, with_mission_name
    from ..keys import KeyNameError
    from ..transport.sessions import DEFAULT_ENDPOINT, SessionOptions, check_endpoints

    spec = load_spec(args.config)
    try:
        setup = with_mission_name(build_mission(spec, args.seed), args.mission)
        listen = tuple(check_endpoints(args.listen or [DEFAULT_ENDPOINT], "--listen"))
        if args.no_journal and (args.resume or args.journal):
            raise ValueError("--no-journal cannot go with --resume or --journal")
        journal = None if args.no_journal else (args.journal or default_journal_path(setup.name, args.out))
        if args.credentials:
            from ..transport.access import MissionCredentials
            credentials = MissionCredentials.read(args.credentials)
            if credentials.mission != setup.name:
                raise ValueError(f"the credentials in {args.credentials} are for mission {credentials.mission}, "
                                 f"not {setup.name}")
        options = CoordinatorOptions(listen=listen, agent_wait_s=args.agent_wait, progress=not args.quiet,
                                     session=SessionOptions(lease_ms=args.lease_ms, config_file=args.zenoh_config,
                                                            credentials=args.credentials),
                                     journal=journal, resume=args.resume, instance=args.instance)
    except (ConfigError, KeyNameError, ValueError) as error:
        raise UserError(str(error)) from None
    if args.show_agents:
        for line in agent_command_lines(spec, setup, f"tcp/{args.show_agents}", args.instance, args.credentials):
            print(line)
        return 0
    try:
        result = run_coordinator(setup, options, args.out, stops=stops)
    except CoordinatorError as error:
        raise UserError(str(error)) from None
    print(summary_line(result))
    if args.out:
        print(f"result written to {args.out}")
    sys.stdout.flush()
    return 0 if result["completed"] else 1
