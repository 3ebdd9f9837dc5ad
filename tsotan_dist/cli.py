"""The ``tsotan`` command line: a thin shell over the library.

Each subcommand lives in ``tsotan_dist.commands.<name>`` and exposes
``add_arguments(parser)`` and ``run(args) -> int``; modules are imported only
when their subcommand runs, so ``tsotan assign`` never loads Zenoh.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    "launch": "start a coordinator and one agent process per robot over Zenoh and run a mission",
    "simulate": "run a mission in one process (no Zenoh)",
    "assign": "solve one task-assignment instance and print the assignment JSON",
    "paths": "run windowed path finding on one instance and print the paths JSON",
    "agent": "run one robot agent process",
    "coordinator": "run the coordinator process",
    "submit": "submit one task to a running mission",
    "render": "draw a finished mission as a GIF or PNG",
    "view": "watch a mission in a web browser, live or replayed from its result",
    "lorr": "run a League of Robot Runners (LoRR 2024) instance by its rules and write its output file",
    "lorr-check": "replay a LoRR output file against its problem: conflicts, obstacles, schedule, tasks recount",
}


class UserError(Exception):
    """Bad input from the user: reported as one line on stderr, exit code 2."""


def _command_module(name: str):
    return importlib.import_module(f"tsotan_dist.commands.{name.replace('-', '_')}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tsotan", description="TSOTAN multi-robot task assignment and path finding")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, help_text in COMMANDS.items():
        command = sub.add_parser(name, help=help_text, description=help_text)
        if only == name:
            _command_module(name).add_arguments(command)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    chosen = next((arg for arg in argv if not arg.startswith("-")), None)
    parser = build_parser(chosen if chosen in COMMANDS else None)
    args = parser.parse_args(argv)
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
