"""The Zenoh session options every client command takes (`tsotan agent`, `submit`, `view`): their argparse
arguments and what they become (`SessionOptions`, the endpoints to connect to).

Here, not in a command module, so that the commands and the view (`tsotan_view`, a library that reads only
the bus) share them without a library importing a CLI module.
"""

from __future__ import annotations

import argparse

from ..errors import UserError


def add_session_arguments(parser: argparse.ArgumentParser, connect_timeout_ms: int) -> None:
    """Zenoh options shared by every client command."""
    from .sessions import DEFAULT_ENDPOINT
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help=f"hub endpoint, repeatable (default {DEFAULT_ENDPOINT})")
    parser.add_argument("--config", metavar="ZENOH.json5",
                        help="a Zenoh JSON5 config file; it decides everything except mode and --connect")
    parser.add_argument("--lease-ms", type=int, default=1000, help="Zenoh lease (default 1000)")
    parser.add_argument("--keep-alive", type=int, default=4, help="keep-alives per lease (default 4)")
    parser.add_argument("--connect-timeout-ms", type=int, default=connect_timeout_ms,
                        help=f"how long one attempt to reach the hub waits (default {connect_timeout_ms})")
    parser.add_argument("--multicast", action="store_true", help="turn Zenoh multicast scouting on (default off)")


def session_options(args: argparse.Namespace):
    from .sessions import SessionOptions
    try:
        return SessionOptions(lease_ms=args.lease_ms, keep_alive=args.keep_alive,
                              multicast_scouting=args.multicast, connect_timeout_ms=args.connect_timeout_ms,
                              config_file=args.config)
    except ValueError as error:
        raise UserError(str(error)) from None


def endpoints(args: argparse.Namespace) -> tuple[str, ...]:
    """--connect, else the endpoints of the --config file, else the default endpoint."""
    from .sessions import DEFAULT_ENDPOINT, check_endpoints
    if args.config and not args.connect:
        return ()
    try:
        return tuple(check_endpoints(args.connect or [DEFAULT_ENDPOINT], "--connect"))
    except ValueError as error:
        raise UserError(str(error)) from None
