"""What a subscriber is handed: plain data copied inside Zenoh's callback, checked against its key.

Two jobs, both about a message reaching its handler as it was published:

* `Delivery` and `Request` are plain copies (key, kind, payload bytes,
  encoding, attachment; for a query also its parameters) taken while Zenoh's
  callback runs, so nothing a handler reads depends on a Zenoh object that
  outlived its callback.
* Key tags. Eclipse Zenoh 1.10 can deliver a sample under the wrong key after
  a client reconnects to its router: the client keeps the router's numeric
  key-expression ids of the old link (`Session.remote_resources` is only
  cleared when the session closes), the router numbers them afresh for the new
  link, and for a moment a message published on ``agents/r17/plan`` is handed
  to the subscriber of ``control`` (measured: bursts of 10-14 samples at one
  reconnect, see tests/transport/test_wrong_key.py). The key named on the
  sample is the wrong one too, so the receiver cannot see it from the sample
  alone. Every message this project publishes therefore carries a tag of the
  key it was published on as its attachment (`tag_options`), and a receiver
  drops a message whose tag names another key (`misdelivered`). A message
  without a tag (a third-party publisher) is taken as before.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import zenoh

log = logging.getLogger(__name__)

TAG_PREFIX = b"tk1:"      # a versioned marker: an attachment that does not start with it is not a tag


@lru_cache(maxsize=65536)
def key_tag(key: str) -> bytes:
    """The attachment that names ``key``: a marker and 8 bytes of its BLAKE2b digest (12 bytes in all)."""
    return TAG_PREFIX + hashlib.blake2b(str(key).encode(), digest_size=8).digest()


def tag_options(key: str) -> dict[str, Any]:
    """Keyword arguments for ``put`` (a publisher's or a session's) that tag the message with ``key``."""
    return {"attachment": key_tag(key)}


def misdelivered(key: str, attachment: bytes | None) -> bool:
    """Whether a message that arrived on ``key`` was tagged with another key."""
    if not attachment or not attachment.startswith(TAG_PREFIX):
        return False
    return attachment != key_tag(key)


def _attachment(item: Any) -> bytes | None:
    attachment = item.attachment
    return attachment.to_bytes() if attachment is not None else None


@dataclass(frozen=True)
class Delivery:
    """A sample as its handler gets it: every field copied before Zenoh's callback returned."""

    key_expr: str
    kind: zenoh.SampleKind
    payload: bytes
    encoding: str
    attachment: bytes | None = None

    @classmethod
    def of(cls, sample: zenoh.Sample) -> Delivery:
        return cls(str(sample.key_expr), sample.kind, sample.payload.to_bytes(), str(sample.encoding),
                   _attachment(sample))

    @property
    def is_put(self) -> bool:
        return self.kind == zenoh.SampleKind.PUT


class Request:
    """A query as its handler gets it: key, parameters, payload and encoding copied in Zenoh's callback.

    Replying still needs Zenoh's query; it is kept for `reply` and `reply_err`
    and dropped by the bridge once the handler is done (`drop`)."""

    __slots__ = ("key_expr", "parameters", "payload", "encoding", "attachment", "_query")

    def __init__(self, query: zenoh.Query) -> None:
        self.key_expr = str(query.key_expr)
        self.parameters = str(query.parameters)
        self.payload: bytes | None = query.payload.to_bytes() if query.payload is not None else None
        self.encoding: str | None = str(query.encoding) if query.payload is not None else None
        self.attachment = _attachment(query)
        self._query = query

    def reply(self, key: str, payload: bytes, **options: Any) -> None:
        self._query.reply(key, payload, **options)

    def reply_err(self, payload: bytes, **options: Any) -> None:
        self._query.reply_err(payload, **options)

    def drop(self) -> None:
        self._query.drop()


class MisdeliveryLog:
    """Counts messages dropped for a wrong key tag, and logs the first of each key pair once."""

    def __init__(self, owner: str = "") -> None:
        self.owner = owner
        self.count = 0
        self._seen: set[str] = set()

    def dropped(self, key: str) -> None:
        self.count += 1
        if key not in self._seen:
            self._seen.add(key)
            log.warning("%sdropped a message delivered on %s that was published on another key (a Zenoh "
                        "reconnect mixed up key ids); %d so far", f"{self.owner}: " if self.owner else "", key,
                        self.count)
