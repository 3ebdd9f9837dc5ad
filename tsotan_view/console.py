"""The console's writes: submissions and cancellations sent on the bus with the submitter's session.

The console (the view's HTTP API) never gets more than a submitter may do:
its writing session is opened with the submitter's credential only, and it
only queries ``tasks/submit`` and ``tasks/cancel``; reading goes through the
viewer's session (tsotan_view/follow.py). A query's replies are collected by
a Zenoh callback and handed to the event loop, so a burst of submissions
costs no thread per request.
"""

from __future__ import annotations

import asyncio

import zenoh

from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import MSGPACK, Message, TaskCancel, TaskCancelReply, TaskReply, TaskSubmit

REPLY_TIMEOUT_S = 5.0


class ConsoleError(RuntimeError):
    """No coordinator answered, or its answer could not be read."""


class BusConsole:
    def __init__(self, session: zenoh.Session, keys: MissionKeys, timeout_s: float = REPLY_TIMEOUT_S) -> None:
        self.session = session
        self.keys = keys
        self.timeout_s = timeout_s

    async def submit(self, request: TaskSubmit) -> TaskReply:
        return TaskReply.decode(*await self._ask(self.keys.tasks_submit, request))

    async def cancel(self, task_id: str) -> TaskCancelReply:
        return TaskCancelReply.decode(*await self._ask(self.keys.tasks_cancel, TaskCancel(task_id)))

    async def _ask(self, key: str, message: Message) -> tuple[bytes, str]:
        loop = asyncio.get_running_loop()
        done: asyncio.Future = loop.create_future()
        answers: list[tuple[bytes, str]] = []

        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is not None:   # copied before the callback returns
                answers.append((reply.ok.payload.to_bytes(), str(reply.ok.encoding)))

        def finished() -> None:
            try:
                loop.call_soon_threadsafe(lambda: done.done() or done.set_result(None))
            except RuntimeError:   # the loop is closed: the process is going away
                pass

        self.session.get(key, zenoh.handlers.Callback(on_reply, finished, indirect=False), payload=message.encode(),
                         encoding=zenoh.Encoding(MSGPACK), timeout=self.timeout_s)
        await done
        if not answers:
            raise ConsoleError(f"no coordinator of mission {self.keys.mission} answered within {self.timeout_s:g} s")
        payload, encoding = answers[0]
        return payload, encoding
