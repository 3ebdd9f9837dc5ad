"""Why a client could not get through, in one line: an unreachable hub, a refused login, a denied key.

Zenoh reports all three alike, or not at all: a session that cannot open
says "Unable to connect to any of [...]. Timeout!" (and a Rust source path)
whether nobody listens there or the hub turned the login away, and a query the
hub's access rules drop simply gets no reply. `open_client` tells the first
two apart with a plain socket connect to the same endpoint once ``open``
failed (something accepts the connection: the hub is there and refused this
client); `denied_or_absent` tells the third from a missing coordinator by
asking for the mission's description (``mission``), which every role of a
secured mission may query.
"""

from __future__ import annotations

import json
import socket

import zenoh

from .sessions import open_guarded, zenoh_reason

PROBE_TIMEOUT_S = 1.0
_PORTED = ("tcp", "tls", "ws", "quic")


class HubError(RuntimeError):
    """A client session that could not get through to the mission's hub (one readable line)."""


class HubUnreachable(HubError):
    """Nothing accepts connections at the hub's endpoints."""


class LoginRefused(HubError):
    """The hub is there but did not admit this client (credential or TLS trust)."""


def endpoints_of(config: zenoh.Config) -> list[str]:
    try:
        return [str(e) for e in json.loads(config.get_json("connect/endpoints"))]
    except (zenoh.ZError, ValueError, TypeError):
        return []


def _user_of(config: zenoh.Config) -> str | None:
    try:
        return json.loads(config.get_json("transport/auth/usrpwd/user"))
    except (zenoh.ZError, ValueError, TypeError):
        return None


def accepts_connections(endpoint: str, timeout_s: float = PROBE_TIMEOUT_S) -> bool | None:
    """Whether something accepts a plain connection at `endpoint` (None: cannot tell for this protocol)."""
    protocol, _, address = endpoint.partition("/")
    address = address.split("#")[0].split("?")[0]
    try:
        if protocol in _PORTED:
            host, _, port = address.rpartition(":")
            with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
                return True
        if protocol == "unixsock-stream":
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
                probe.settimeout(timeout_s)
                probe.connect(address)
                return True
    except (OSError, ValueError):
        return False
    return None


def diagnose_open_failure(config: zenoh.Config, error: zenoh.ZError) -> HubError:
    """The one-line error for a client session that did not open."""
    endpoints = endpoints_of(config)
    where = ", ".join(endpoints) or "the configured endpoints"
    if any(accepts_connections(endpoint) for endpoint in endpoints):
        user = _user_of(config)
        tls = any(endpoint.startswith("tls/") for endpoint in endpoints)
        who = f"user {user!r}" if user else "a client without a user name"
        trust = ", or this client does not trust its TLS certificate (wrong CA)" if tls else ""
        return LoginRefused(f"the hub at {where} refused the login of {who} (wrong or missing password, "
                            f"a user it does not know{trust})")
    if endpoints:
        return HubUnreachable(f"cannot reach the mission's hub at {where}: nothing accepts connections there "
                              f"(is the coordinator running, the address and port right?)")
    return HubUnreachable(f"cannot reach the mission's hub: {zenoh_reason(error)}")


def open_client(config: zenoh.Config) -> zenoh.Session:
    """`open_guarded` for a client whose failure says why (`HubUnreachable`, `LoginRefused`)."""
    try:
        return open_guarded(config)
    except zenoh.ZError as error:
        raise diagnose_open_failure(config, error) from None


def mission_answers(session: zenoh.Session, mission_key: str, timeout_s: float = 2.0) -> bool:
    """Whether the mission's coordinator answers a query for its description (every role may ask)."""
    try:
        return any(reply.ok is not None for reply in session.get(mission_key, timeout=timeout_s))
    except zenoh.ZError:
        return False
