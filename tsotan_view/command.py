"""``tsotan view``: serve the page for a live mission (``--mission NAME``) or a finished one (``RESULT.json``)."""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import signal
from pathlib import Path

from tsotan_dist.errors import UserError
from tsotan_dist.transport.session_args import add_session_arguments, endpoints, session_options

DEFAULT_PORT = 8470
DEFAULT_HOST = "127.0.0.1"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("result", nargs="?", type=Path, metavar="RESULT.json",
                        help="replay this finished mission (with a time slider) instead of following a live one")
    parser.add_argument("--mission", help="the live mission to follow (its Zenoh keys tsotan/<mission>/)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"HTTP port of the page (default {DEFAULT_PORT}; 0: any free port)")
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help=f"address the page is served on (default {DEFAULT_HOST}; 0.0.0.0 for other machines)")
    parser.add_argument("--submitter-config", metavar="ZENOH.json5",
                        help="the submitter's Zenoh credential (e.g. RESULT.submitter.json5): the page and the API "
                             "may then submit and cancel tasks (printed URL: the write token)")
    parser.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                        help="a host name the page may be reached by besides loopback (repeatable)")
    add_session_arguments(parser, connect_timeout_ms=5000)


def run(args: argparse.Namespace) -> int:
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be in [0, 65535], got {args.port}")
    if args.submitter_config is not None and not Path(args.submitter_config).is_file():
        raise UserError(f"no such file: {args.submitter_config}")
    if args.result is not None:
        if args.mission:
            raise UserError("give either RESULT.json (a replay) or --mission NAME (live), not both")
        source = _replay_source(args.result)
        what = f"replay of {args.result}"
    else:
        if not args.mission:
            raise UserError("give --mission NAME to follow a live mission, or a RESULT.json to replay")
        source, what = None, f"mission {args.mission}, live"
    try:
        asyncio.run(_main(args, source, what))
    except OSError as error:
        raise UserError(f"cannot serve on {args.host}:{args.port}: {error.strerror or error}") from None
    return 0


def _replay_source(path: Path):
    from tsotan_dist.render import RenderError

    from .replay import replay_document
    from .server import ReplaySource
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"no such file: {path}") from None
    except (OSError, ValueError) as error:
        raise UserError(f"cannot read {path}: {error}") from None
    try:
        return ReplaySource(replay_document(result))
    except RenderError as error:
        raise UserError(f"{path}: {error}") from None


def _doors(args: argparse.Namespace, mission: str):
    from .doors import Doors, view_tokens

    read, write = view_tokens(mission, args.config, args.submitter_config)
    return Doors.for_host(read, write, args.host, tuple(args.allow_host))


async def _main(args: argparse.Namespace, source, what: str) -> None:
    from .server import bound_port, serve

    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    if source is not None:
        doors = _doors(args, source.document["info"]["mission"])
        runner = await serve(source, args.host, args.port, doors)
        try:
            _announce(args.host, bound_port(runner), what, doors)
            await stop.wait()
        finally:
            await runner.cleanup()
        return
    await _follow(args, stop, what)


async def _follow(args: argparse.Namespace, stop: asyncio.Event, what: str) -> None:
    import zenoh

    from tsotan_dist.keys import KeyNameError, MissionKeys
    from tsotan_dist.transport.sessions import client_config, close_session, open_guarded

    from .console import BusConsole
    from .follow import BusFollower
    from .model import MissionView
    from .server import LiveSource, bound_port, serve

    try:
        keys = MissionKeys(args.mission)
    except KeyNameError as error:
        raise UserError(str(error)) from None
    config = client_config(endpoints(args), session_options(args))
    try:
        session = open_guarded(config)
    except zenoh.ZError as error:
        raise UserError(f"cannot reach the mission's hub: {str(error).splitlines()[0]}") from None
    writer = None
    try:
        if args.submitter_config is not None:
            # The console writes with the submitter's credential only (tsotan_view/console.py).
            writing = client_config(endpoints(args), dataclasses.replace(session_options(args),
                                                                         config_file=args.submitter_config))
            try:
                writer = open_guarded(writing)
            except zenoh.ZError as error:
                raise UserError(f"cannot reach the mission's hub as the submitter: "
                                f"{str(error).splitlines()[0]}") from None
        source = LiveSource(MissionView(keys.mission))
        follower = BusFollower(session, keys, source.view, source.changed)
        await follower.start()
        doors = _doors(args, keys.mission)
        runner = await serve(source, args.host, args.port, doors,
                             BusConsole(writer, keys) if writer is not None else None)
        try:
            _announce(args.host, bound_port(runner), what, doors)
            await stop.wait()
        finally:
            follower.close()
            await runner.cleanup()
    finally:
        if writer is not None:
            close_session(writer)
        close_session(session)


def _announce(host: str, port: int, what: str, doors) -> None:
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    token = doors.write_token or doors.read_token
    access = "read and write" if doors.write_token else "read-only"
    print(f"tsotan view: http://{shown}:{port}/?token={token} ({what}, {access}; Ctrl-C to stop)", flush=True)
