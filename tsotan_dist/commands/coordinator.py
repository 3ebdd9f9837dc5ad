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
    parser.add_argument("--keep-rejected", type=int, default=1000, metavar="N",
                        help="refused submissions kept in memory, journal and result (all are counted; default 1000)")
    parser.add_argument("--submit-rate", type=float, default=200.0, metavar="PER_S",
                        help="submissions answered per second (bursts of 5 s worth); beyond, a submission is "
                             "refused with a reply saying so (default 200; 0: no limit)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_mission_arguments(parser)
    parser.add_argument("--credentials", metavar="DIR",
                        help="the mission's credentials (the folder `tsotan credentials` writes, or a launch's "
                             "RESULT.secrets.json): authenticate every client, apply the mission's access rules, "
                             "TLS if they hold a certificate; --listen defaults to their hub endpoint")
    parser.add_argument("--insecure", action="store_true",
                        help="run an open hub without --credentials (anyone who reaches it can read and write "
                             "the mission): for experiments on a trusted machine")
    parser.add_argument("--instance", help="this mission run's id, as its agents are told (default: a random one; "
                        "--resume keeps the journaled run's)")
    parser.add_argument("--agent-wait", type=float, default=60.0, help="seconds to wait for every robot (default 60)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    parser.add_argument("--journal", type=Path, metavar="PATH",
                        help="journal the mission to this SQLite file (default: next to --out as "
                             "NAME.journal.sqlite, else results/<mission>.journal.sqlite)")
    parser.add_argument("--no-journal", action="store_true", help="do not journal (no --resume after a crash)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the mission a killed coordinator left in the journal")
    parser.add_argument("--show-agents", nargs="?", const="", metavar="ENDPOINT",
                        help="print the `tsotan agent` command of every robot and exit: connecting to ENDPOINT "
                             "(HOST:PORT gets tls/ for TLS credentials, else tcp/; default: the credentials' hub), "
                             "each with its own credential file")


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
    """Every robot's `tsotan agent` command; with `credentials` (the hub's), each names its own robot file."""
    import shlex

    from agents.robot import agent_command

    lines = []
    for robot in setup.robots:
        extra = ["--credentials", robot_credential_file(credentials, robot.id)] if credentials else []
        command = agent_command(setup.name, robot, [connect], instance=instance, extra=extra,
                                **agent_map_source(spec))
        lines.append(shlex.join(["tsotan", "agent", *command[3:]]))
    return lines


def robot_credential_file(credentials: str, robot_id: str) -> str:
    """The file holding robot `robot_id`'s secret alone, beside the hub's credentials (a folder or a
    launch's RESULT.secrets.json); the hub's own file for credentials made before robots had files."""
    from ..transport.deployment import credential_files
    path = credential_files(credentials).robot(robot_id)
    return str(path) if path.is_file() else str(credentials)


def show_agents_endpoint(asked: str, credentials) -> str:
    """Where `--show-agents` tells the robots to connect: an endpoint as given, HOST:PORT with the
    credentials' scheme, or the credentials' hub endpoint."""
    from ..transport.sessions import check_endpoints
    if not asked:
        if credentials is None or credentials.hub is None:
            raise ValueError("--show-agents needs the hub's ENDPOINT (these credentials do not name it)")
        return credentials.hub
    if "/" not in asked:
        asked = f"{'tls' if credentials is not None and credentials.tls else 'tcp'}/{asked}"
    return check_endpoints([asked], "--show-agents")[0]


def listen_endpoint(hub: str) -> str:
    """Where a hub whose clients reach it on `hub` listens by default: that address if it is an IP
    address (of this machine), else every interface (a name may resolve to an outside address)."""
    import ipaddress

    from ..transport.deployment import endpoint_host
    scheme, _, address = hub.partition("/")
    host = endpoint_host(hub)
    port = address.rpartition(":")[2]
    try:
        ipaddress.ip_address(host)
        return hub
    except ValueError:
        return f"{scheme}/0.0.0.0:{port}"


def run(args: argparse.Namespace) -> int:
    from coordinator.service import StopSignals
    # From the first moment: a SIGTERM while the mission is built still ends with its (empty) result.
    with StopSignals() as stops:
        return _run(args, stops)


def _run(args: argparse.Namespace, stops) -> int:
    from coordinator.journal import default_journal_path
    from coordinator.service import CoordinatorError, CoordinatorOptions, run_coordinator, with_mission_name
    from ..keys import KeyNameError
    from ..transport.access import CredentialsError, MissionCredentials
    from ..transport.sessions import DEFAULT_ENDPOINT, SessionOptions, check_endpoints

    spec = load_spec(args.config)
    try:
        setup = with_mission_name(build_mission(spec, args.seed), args.mission)
        credentials = None
        if args.credentials:
            credentials = MissionCredentials.read(args.credentials)
            if credentials.mission != setup.name:
                raise ValueError(f"the credentials in {args.credentials} are for mission {credentials.mission}, "
                                 f"not {setup.name}")
            if credentials.dictionary is None:
                raise ValueError(f"{args.credentials} holds one role's credential, not the hub's: pass the folder "
                                 f"`tsotan credentials` wrote (or its secrets.json)")
            missing = sorted({robot.id for robot in setup.robots} - set(credentials.robot_ids))
            if missing:
                raise ValueError(f"the credentials in {args.credentials} have no secret for robot(s) "
                                 f"{', '.join(missing)}: make them again from this config")
        if args.show_agents is not None:
            connect = show_agents_endpoint(args.show_agents, credentials)
            for line in agent_command_lines(spec, setup, connect, args.instance, args.credentials):
                print(line)
            return 0
        if args.no_journal and (args.resume or args.journal):
            raise ValueError("--no-journal cannot go with --resume or --journal")
        if credentials is None and not args.insecure:
            if args.zenoh_config:
                raise ValueError("refusing to start a hub without the mission's access rules (--zenoh-config alone "
                                 "sets none: any admitted client could stop the mission). Pass --credentials DIR "
                                 "(tsotan credentials CONFIG --hub ENDPOINT --out DIR [--tls]) as well, or --insecure")
            raise ValueError("refusing to start an open hub: anyone who reaches it could read and steer the mission. "
                             "Make credentials (tsotan credentials CONFIG --hub ENDPOINT --out DIR) and pass "
                             "--credentials DIR, or pass --insecure on a trusted machine")
        default_listen = listen_endpoint(credentials.hub) if credentials is not None and credentials.hub else \
            DEFAULT_ENDPOINT
        listen = tuple(check_endpoints(args.listen or [default_listen], "--listen"))
        if credentials is not None and credentials.tls and any(not e.startswith("tls/") for e in listen):
            raise ValueError("these credentials are for a TLS hub: listen on tls/... endpoints only")
        journal = None if args.no_journal else (args.journal or default_journal_path(setup.name, args.out))
        if args.resume and not Path(journal).exists():     # said before any warning: one line, exit 2
            raise ValueError(f"no journal at {journal} to resume from (without --resume, the mission starts "
                             f"afresh)")
        options = CoordinatorOptions(listen=listen, agent_wait_s=args.agent_wait, progress=not args.quiet,
                                     session=SessionOptions(lease_ms=args.lease_ms, config_file=args.zenoh_config,
                                                            credentials=args.credentials),
                                     journal=journal, resume=args.resume, instance=args.instance,
                                     keep_rejected=args.keep_rejected,
                                     submit_rate=args.submit_rate if args.submit_rate else None)
    except (ConfigError, KeyNameError, CredentialsError, ValueError) as error:
        raise UserError(str(error)) from None
    if credentials is None:
        who = "any client it admits" if args.zenoh_config else "anyone who reaches it"
        print(f"tsotan coordinator: warning: --insecure: the hub on {listen[0]} has no access rules, {who} can "
              f"read and write mission {setup.name}", file=sys.stderr, flush=True)
    try:
        result = run_coordinator(setup, options, args.out, stops=stops)
    except CoordinatorError as error:
        raise UserError(str(error)) from None
    print(summary_line(result))
    if args.out:
        print(f"result written to {args.out}")
    sys.stdout.flush()
    return 0 if result["completed"] else 1
