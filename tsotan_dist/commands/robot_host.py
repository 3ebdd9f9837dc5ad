"""``tsotan robot-host FILE``: several robot agents in one process (`agents.host`), for large test fleets.

FILE (``-``: standard input) is JSON, ``{"agents": [ARGS, ...]}``, where each
ARGS is the argument list of one ``tsotan agent`` (``["--mission", "m",
"--id", "r0", ...]``): each agent is parsed and checked exactly as that
command would, and runs as it would alone. `tsotan launch
--robots-per-process K` writes these lists to its hosts' standard input.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys

from ..cli import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help='JSON {"agents": [[tsotan agent arguments], ...]}, or - for standard input')
    parser.add_argument("--mission", help="the mission every agent must serve (checked; it also names the host "
                                          "in a process list)")
    parser.add_argument("--log-level", default="warning", choices=("debug", "info", "warning", "error"),
                        help="what the host and its agents log on stderr (default warning)")


def read_agent_lists(text: str, where: str) -> list[list[str]]:
    """The agents' argument lists in a robot host's JSON, or a one-line `UserError`."""
    try:
        lists = json.loads(text)["agents"]
    except (ValueError, KeyError, TypeError):
        raise UserError(f'{where}: expected JSON {{"agents": [[tsotan agent arguments], ...]}}') from None
    if not isinstance(lists, list) or not lists or \
            not all(isinstance(each, list) and all(isinstance(a, str) for a in each) for each in lists):
        raise UserError(f"{where}: \"agents\" must be a non-empty list of lists of strings")
    return lists


def run(args: argparse.Namespace) -> int:
    from agents.host import run_host
    from ..cli import build_parser
    from ..transport.diagnosis import HubError
    from .agent import agent_config

    where = "standard input" if args.file == "-" else args.file
    try:
        text = sys.stdin.read() if args.file == "-" else open(args.file, encoding="utf-8").read()
    except OSError as error:
        raise UserError(f"{where}: {error.strerror or error}") from None
    parser = build_parser("agent").commands["agent"]
    grids: dict = {}
    configs = []
    for number, argv in enumerate(read_agent_lists(text, where)):
        try:
            parsed = parser.parse_args(argv)
        except SystemExit:         # argparse said why on stderr
            raise UserError(f"{where}: agent {number}: bad tsotan agent arguments") from None
        try:
            configs.append(agent_config(parsed, grids))
        except UserError as error:
            raise UserError(f"{where}: agent {number}: {error}") from None
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.mission is not None and any(config.mission != args.mission for config in configs):
        raise UserError(f"{where}: an agent serves another mission than --mission {args.mission}")
    ids = [config.spec.id for config in configs]
    if len(set(ids)) != len(ids):
        raise UserError(f"{where}: a robot id appears twice")
    try:
        return asyncio.run(run_host(configs))
    except (ValueError, HubError) as error:
        raise UserError(str(error)) from None
