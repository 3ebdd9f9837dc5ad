"""The ``tsotan`` command line: a thin shell over the library.

Each subcommand lives in ``tsotan_dist.commands.<name>`` and exposes
``add_arguments(parser)`` and ``run(args) -> int``; modules are imported only
when their subcommand runs, so ``tsotan assign`` never loads Zenoh.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .errors import UserError

__all__ = ["COMMANDS", "UserError", "build_parser", "main"]

COMMANDS = {
    "launch": "start a coordinator and one agent process per robot over Zenoh and run a mission",
    "simulate": "run a mission in one process (no Zenoh)",
    "assign": "solve one task-assignment instance and print the assignment JSON",
    "paths": "run windowed path finding on one instance and print the paths JSON",
    "agent": "run one robot agent process",
    "robot-host": "run several robot agents in one process (tsotan launch --robots-per-process; tests)",
    "coordinator": "run the coordinator process",
    "credentials": "make a mission's credentials for a deployment (hub, one file per robot, clients, TLS)",
    "submit": "submit one task to a running mission",
    "cancel": "cancel a task of a running mission",
    "render": "draw a finished mission as a GIF or PNG",
    "view": "watch a mission in a web browser, live or replayed from its result",
    "lorr": "run a League of Robot Runners (LoRR 2024) instance by its rules and write its output file",
    "lorr-check": "replay a LoRR output file against its problem: conflicts, obstacles, schedule, tasks recount",
}


def _command_module(name: str):
    return importlib.import_module(f"tsotan_dist.commands.{name.replace('-', '_')}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tsotan", description="TSOTAN multi-robot task assignment and path finding")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    parser.commands = {}             # name -> its subparser
    for name, help_text in COMMANDS.items():
        command = parser.commands[name] = sub.add_parser(name, help=help_text, description=help_text)
        if only == name:
            _command_module(name).add_arguments(command)
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("tsotan-dist")
    except PackageNotFoundError:       # run from a checkout that was never installed
        return "(not installed)"


def _unrecognized(command: str, extra: list[str]) -> None:
    """Refuse options `command` does not take with its own usage (argparse would print the top-level one),
    naming the commands that do take them."""
    words = " ".join(extra)
    for option in (arg.split("=")[0] for arg in extra if arg.startswith("--")):
        owners = [f"tsotan {name}" for name in COMMANDS if name != command and
                  any(option in action.option_strings for action in build_parser(name).commands[name]._actions)]
        if owners:
            words += f" ({option} is an option of {', '.join(owners)})"
            break
    build_parser(command).commands[command].error(f"unrecognized arguments: {words}")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    chosen = next((arg for arg in argv if not arg.startswith("-")), None)
    parser = build_parser(chosen if chosen in COMMANDS else None)
    args, extra = parser.parse_known_args(argv)
    if extra:
        _unrecognized(args.command, extra)
    try:
        return int(_command_module(args.command).run(args) or 0)
    except UserError as error:
        print(f"tsotan {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tsotan {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
