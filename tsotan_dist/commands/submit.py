"""``tsotan submit``: submit one task to a running mission and print the coordinator's reply.

``tsotan submit --mission M X Y`` submits a one-cell task; ``X Y X Y ...`` a
task of several errands, visited in that order by one robot.

Exit code 0 when the task was accepted, 1 when it was rejected (the reason on
stderr), 2 when it did not get through, with one line saying why: the hub is
unreachable, it refused the login, it does not let this credential submit, or
no coordinator of the mission answered (`tsotan_dist.transport.diagnosis`).
"""

from __future__ import annotations

import argparse
import json
import sys

from ..cli import UserError
from ..keys import KeyNameError, MissionKeys
from ..protocol import MAX_COORD, MSGPACK, ProtocolError, TaskReply, TaskSubmit
from ..transport.session_args import add_session_arguments, endpoints, session_options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", required=True, help="mission name")
    parser.add_argument("cells", type=int, nargs="+", metavar="X Y",
                        help="the task's cell as column row; more pairs: a task of several errands, in order")
    parser.add_argument("--id", help="task id (submitting the same id and cells again is harmless)")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the reply (default 5)")
    add_session_arguments(parser, connect_timeout_ms=2000)


def run(args: argparse.Namespace) -> int:
    import zenoh
    from ..transport.diagnosis import HubError, mission_answers, open_client
    from ..transport.sessions import client_config, close_session, zenoh_reason

    if len(args.cells) % 2:
        raise UserError(f"cells come as X Y pairs: {len(args.cells)} numbers given")
    errands = tuple(zip(args.cells[::2], args.cells[1::2]))
    # The protocol's range check would speak of fields, not of the map (which the coordinator checks).
    for x, y in errands:
        if min(x, y) < 0 or max(x, y) > MAX_COORD:
            raise UserError(f"cell ({x}, {y}) is outside the map: cell coordinates are in [0, {MAX_COORD}]")
    try:
        keys = MissionKeys(args.mission)
        request = TaskSubmit(*errands[0], args.id, errands if len(errands) > 1 else ())
    except (KeyNameError, ProtocolError) as error:
        raise UserError(str(error)) from None
    if not args.timeout > 0:
        raise UserError("--timeout must be positive")
    config = client_config(endpoints(args), session_options(args))
    try:
        session = open_client(config)
    except HubError as error:
        raise UserError(str(error)) from None
    try:
        replies = list(session.get(keys.tasks_submit, payload=request.encode(), encoding=zenoh.Encoding(MSGPACK),
                                   timeout=args.timeout))
        answers = [r.ok for r in replies if r.ok is not None]
        denied = not answers and mission_answers(session, keys.mission_info)
    except zenoh.ZError as error:
        raise UserError(f"the submission failed: {zenoh_reason(error)}") from None
    finally:
        close_session(session)
    if denied:
        raise UserError(f"the hub does not let this credential submit tasks to mission {args.mission!r} "
                        f"(its access rules dropped the query: use the mission's submitter.json5)")
    if not answers:
        raise UserError(f"no coordinator of mission {args.mission!r} answered within {args.timeout:g} s "
                        f"(is the mission name right, its coordinator still running?)")
    try:
        reply = TaskReply.decode(answers[0].payload.to_bytes(), answers[0].encoding)
    except ProtocolError as error:
        raise UserError(f"unreadable reply from the coordinator: {error.reason}") from None
    print(json.dumps(reply.to_dict()))
    if not reply.accepted:
        print(f"tsotan submit: rejected: {reply.reason}", file=sys.stderr)
        return 1
    return 0
