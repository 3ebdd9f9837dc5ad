"""``tsotan credentials CONFIG --hub ENDPOINT --out DIR``: a mission's credentials for a deployment.

Writes the folder `tsotan coordinator CONFIG --credentials DIR` takes as it is
(`tsotan_dist.transport.deployment`): the hub's files, one file per robot
holding only that robot's secret, the submitter's and viewer's Zenoh client
configs with the hub's real endpoint and, with ``--tls``, a CA and the hub's
certificate for ``--names`` (the endpoint's host is always one of them).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cli import UserError
from ..config import ConfigError
from ..keys import KeyNameError
from ..mission import build_mission
from .coordinator import load_spec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", nargs="?", help="mission config (TOML); its robots get one credential each "
                                                  "(default: the built-in demo mission)")
    parser.add_argument("--hub", required=True, metavar="ENDPOINT",
                        help="where clients reach the hub, e.g. tcp/10.0.0.5:7447, tls/hub.example.org:7447 "
                             "or HOST:PORT (tls/ with --tls, else tcp/)")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="the folder to write (created)")
    parser.add_argument("--mission", help="mission name (default: the config's)")
    parser.add_argument("--seed", type=int, help="mission seed, if the config's robots depend on it")
    parser.add_argument("--tls", action="store_true",
                        help="make a CA and the hub's TLS certificate; every client file trusts that CA")
    parser.add_argument("--names", nargs="+", default=[], metavar="NAME",
                        help="with --tls: more host names or IP addresses the hub's certificate is valid for")
    parser.add_argument("--lease-ms", type=int, default=1000, help="Zenoh lease in the client files (default 1000)")
    parser.add_argument("--force", action="store_true", help="replace the mission's files if DIR holds them")


def run(args: argparse.Namespace) -> int:
    from coordinator.service import with_mission_name
    from ..transport.access import CredentialsError
    from ..transport.deployment import CredentialFiles, write_credentials

    if args.names and not args.tls:
        raise UserError("--names goes with --tls (the names of the hub's certificate)")
    spec = load_spec(args.config)
    try:
        setup = with_mission_name(build_mission(spec, args.seed), args.mission)
        files = CredentialFiles(args.out)
        robot_ids = [robot.id for robot in setup.robots]
        credentials = write_credentials(files, setup.name, robot_ids, args.hub, lease_ms=args.lease_ms,
                                        tls_names=args.names if args.tls else None, force=args.force)
    except (ConfigError, KeyNameError, CredentialsError, ValueError) as error:
        raise UserError(str(error)) from None
    config = f" {args.config}" if args.config else ""
    print(f"tsotan credentials: mission {setup.name}, hub {credentials.hub}: {len(robot_ids)} robot files, "
          f"submitter and viewer configs{', CA and hub certificate' if args.tls else ''} in {args.out}/ (all 0600)")
    print(f"  on the hub:      tsotan coordinator{config} --mission {setup.name} --credentials {args.out}")
    print(f"  robot commands:  tsotan coordinator{config} --mission {setup.name} --credentials {args.out} "
          f"--show-agents")
    print(f"  to each robot:   its own {files.robot('<id>').name} only")
    print(f"  task generators: tsotan submit --mission {setup.name} --config {files.submitter} X Y")
    return 0
