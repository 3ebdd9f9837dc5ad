"""What `AioBridge` hands a handler: plain copies taken in Zenoh's callback, and only messages of its key."""

from __future__ import annotations

import asyncio

import zenoh

from tsotan_dist.transport.aio import AioBridge
from tsotan_dist.transport.delivery import Delivery, Request, key_tag, misdelivered, tag_options


def test_a_tag_names_one_key():
    assert key_tag("m/a") == key_tag("m/a") and key_tag("m/a") != key_tag("m/b")
    assert not misdelivered("m/a", key_tag("m/a"))
    assert misdelivered("m/a", key_tag("m/b"))
    # Untagged messages (third-party publishers) and foreign attachments are taken as before.
    assert not misdelivered("m/a", None) and not misdelivered("m/a", b"trace-id=42")


async def _gather(predicate, timeout: float = 5.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout
    while not predicate() and asyncio.get_running_loop().time() < deadline:
        await asyncio.sleep(0.01)


def test_handlers_get_plain_copies_and_never_another_keys_message(hub, client, keys):
    async def scenario():
        bridge = AioBridge(client)
        got: list = []
        bridge.subscribe(keys.clock, got.append)
        await asyncio.sleep(0.2)
        hub.put(keys.clock, b"one", encoding=zenoh.Encoding("application/msgpack"), **tag_options(keys.clock))
        hub.put(keys.clock, b"forged", **tag_options(keys.occupied))   # what a reconnect can deliver
        hub.put(keys.clock, b"untagged")
        await _gather(lambda: len(got) >= 2 and bridge.misdelivered.count >= 1)
        await asyncio.sleep(0.2)
        bridge.close()
        return got, bridge.misdelivered.count

    got, dropped = asyncio.run(scenario())
    assert [d.payload for d in got] == [b"one", b"untagged"] and dropped == 1
    first = got[0]
    assert isinstance(first, Delivery) and first.is_put and first.key_expr == keys.clock
    assert type(first.payload) is bytes and first.encoding == "application/msgpack"
    assert first.attachment == key_tag(keys.clock)


def test_query_handlers_get_copies_and_can_reply(hub, client, keys):
    async def scenario():
        bridge = AioBridge(client)
        seen: list = []

        def answer(request: Request) -> None:
            seen.append((request.key_expr, request.parameters, request.payload, request.encoding))
            request.reply(keys.agent_cost("r0"), b"reply")
        bridge.queryable(keys.agent_cost("r0"), answer)
        await asyncio.sleep(0.2)
        replies = await asyncio.to_thread(
            lambda: list(hub.get(f"{keys.agent_cost('r0')}?round=3", payload=b"ask",
                                 encoding=zenoh.Encoding("application/msgpack"), timeout=5.0)))
        bridge.close()
        return seen, [reply.ok.payload.to_bytes() for reply in replies if reply.ok is not None]

    seen, replies = asyncio.run(scenario())
    assert seen == [(keys.agent_cost("r0"), "round=3", b"ask", "application/msgpack")]
    assert replies == [b"reply"]
