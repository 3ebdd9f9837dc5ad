"""``tsotan cancel``: cancel a task of a running mission and print the coordinator's reply.

Exit code 0 when the task is cancelled (now or before), 1 when it could not be
(already done, or unknown; the reason on stderr), 2 when no coordinator answered.
The coordinator answers once the mission has taken the cancellation in (about
one tick), so the reply is the mission's own.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..cli import UserError
from ..keys import KeyNameError, MissionKeys
from ..protocol import MSGPACK, ProtocolError, TaskCancel, TaskCancelReply
from .agent import add_session_arguments, endpoints, session_options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", required=True, help="mission name")
    parser.add_argument("id", help="the id of the task to cancel")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the reply (default 5)")
    add_session_arguments(parser, connect_timeout_ms=2000)


def run(args: argparse.Namespace) -> int:
    import zenoh
    from ..transport.sessions import client_config, open_session

    try:
        keys = MissionKeys(args.mission)
        request = TaskCancel(args.id)
    except (KeyNameError, ProtocolError) as error:
        raise UserError(str(error)) from None
    if not args.timeout > 0:
        raise UserError("--timeout must be positive")
    config = client_config(endpoints(args), session_options(args))
    try:
        with open_session(config) as session:
            replies = list(session.get(keys.tasks_cancel, payload=request.encode(), encoding=zenoh.Encoding(MSGPACK),
                                       timeout=args.timeout))
    except zenoh.ZError as error:
        raise UserError(f"cannot reach the mission's hub: {str(error).splitlines()[0]}") from None
    answers = [r.ok for r in replies if r.ok is not None]
    if not answers:
        raise UserError(f"no coordinator of mission {args.mission!r} answered within {args.timeout:g} s")
    try:
        reply = TaskCancelReply.decode(answers[0].payload.to_bytes(), answers[0].encoding)
    except ProtocolError as error:
        raise UserError(f"unreadable reply from the coordinator: {error.reason}") from None
    print(json.dumps(reply.to_dict()))
    if reply.status != "cancelled":
        print(f"tsotan cancel: {reply.status}: {reply.reason}", file=sys.stderr)
        return 1
    return 0
