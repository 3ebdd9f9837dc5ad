"""The view's doors: who may read or write through its web server, and what a bad request gets.

* **Tokens.** Every route (the page, its files, the API, ``/ws``) needs a
  token: the *read* token shows the mission, the *write* token (only when the
  console holds the submitter's credential) also submits and cancels. A
  client gives it as ``Authorization: Bearer TOKEN``, as ``?token=TOKEN``, or
  as the ``tsotan_token`` cookie the page sets when opened with ``?token=``
  (HttpOnly, SameSite=Strict: another site's page never sends it). With a
  Zenoh credential file, the token is derived from its secret (HMAC-SHA256 of
  the secret and the mission name), so whoever holds the viewer's file (or
  the submitter's) can open the page and no other file is needed; without
  one, a random token per process. ``tsotan view`` prints the URL with it.
* **Host and Origin.** A request whose ``Host`` is not a loopback name
  (127.0.0.1, localhost, ::1), the address the view listens on, or a name
  given with ``--allow-host``, is refused (421): a DNS-rebinding page names
  its own host. A request carrying an ``Origin`` (browsers send one on every
  cross-origin fetch, POST and WebSocket) must be of the view's own origin,
  host *and port* (403; a page on another port of the same machine is another
  origin, though the same *site*, so the cookie alone would not stop it), and
  one a browser marks ``Sec-Fetch-Site`` other than ``same-origin`` (a script
  or image tag of another page) is refused too: a page from another origin
  reads nothing, not even over ``/ws``.
* **Bad requests** get a 4xx, never a 500: an exception in a handler is a
  one-line log and a 400 (its type only); aiohttp's own log of malformed HTTP
  is kept to one line, never a traceback on the operator's terminal.
* **Timeouts.** A connection must send its first request's headers within
  `HEADER_TIMEOUT_S` (a client trickling them in, slowloris, is cut off); an
  idle keep-alive connection closes after `IDLE_TIMEOUT_S`; a WebSocket
  that stops answering pings closes after its heartbeat.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import json
import logging
import secrets
from dataclasses import dataclass, field
from pathlib import Path

from aiohttp import web
from aiohttp.web_protocol import RequestHandler

log = logging.getLogger("tsotan.view")

HEADER_TIMEOUT_S = 10.0
IDLE_TIMEOUT_S = 30.0
COOKIE = "tsotan_token"
LOOPBACK = frozenset({"127.0.0.1", "localhost", "::1"})
READ, WRITE = "read", "write"
ROLE = web.RequestKey("role", str)


def derived_token(secret: str, mission: str, purpose: str) -> str:
    """A token only the holder of `secret` can compute (and the view, which holds it too)."""
    digest = hmac.new(secret.encode(), f"tsotan view {purpose} {mission}".encode(), hashlib.sha256).digest()
    return digest[:18].hex()


def credential_secret(config_file: str | Path | None) -> str | None:
    """The password of a Zenoh client config as `tsotan launch` writes it (plain JSON), or None."""
    if config_file is None:
        return None
    try:
        data = json.loads(Path(config_file).read_text(encoding="utf-8"))
        return str(data["transport"]["auth"]["usrpwd"]["password"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def view_tokens(mission: str, viewer_config: str | Path | None,
                submitter_config: str | Path | None) -> tuple[str, str | None]:
    """(read token, write token or None): derived from the credential files, else random."""
    viewer = credential_secret(viewer_config)
    read = derived_token(viewer, mission, READ) if viewer else secrets.token_hex(18)
    submitter = credential_secret(submitter_config) if submitter_config is not None else None
    write = derived_token(submitter, mission, WRITE) if submitter else (
        secrets.token_hex(18) if submitter_config is not None else None)
    return read, write


def host_name(value: str) -> str:
    """The host of a Host header or an Origin's authority, without port or brackets, lower case."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1:value.find("]")] if "]" in value else value
    if value.count(":") == 1:
        return value.split(":", 1)[0]
    return value


@dataclass(frozen=True)
class Doors:
    read_token: str
    write_token: str | None = None
    hosts: frozenset[str] = field(default=LOOPBACK)

    @classmethod
    def for_host(cls, read_token: str, write_token: str | None, bind_host: str,
                 allowed: tuple[str, ...] = ()) -> Doors:
        hosts = set(LOOPBACK) | {host_name(name) for name in allowed}
        if bind_host not in ("", "0.0.0.0", "::"):
            hosts.add(host_name(bind_host))
        return cls(read_token, write_token, frozenset(hosts))

    def role(self, token: str | None) -> str | None:
        if token is None:
            return None
        if self.write_token is not None and hmac.compare_digest(token, self.write_token):
            return WRITE
        if hmac.compare_digest(token, self.read_token):
            return READ
        return None

    def origin_allowed(self, origin: str, host: str) -> bool:
        """Same origin only: the Origin's host and port are the ones the request was sent to (another
        port of this machine is another origin), and that host is one this view serves."""
        scheme, _, authority = origin.partition("://")
        authority = authority.split("/", 1)[0].lower()
        return scheme in ("http", "https") and authority == host.strip().lower() and host_name(authority) in self.hosts


def _token(request: web.Request) -> str | None:
    header = request.headers.get("Authorization", "")
    if header.startswith("Bearer "):
        return header[7:].strip()
    return request.query.get("token") or request.cookies.get(COOKIE)


def _error(status: int, message: str) -> web.Response:
    return web.json_response({"error": message}, status=status)


def doors_middleware(doors: Doors):
    @web.middleware
    async def guard(request: web.Request, handler):
        if host_name(request.headers.get("Host", "")) not in doors.hosts:
            return _error(421, "this view does not serve that host name")
        origin = request.headers.get("Origin")
        if origin is not None and not doors.origin_allowed(origin, request.headers.get("Host", "")):
            return _error(403, "requests from another origin are refused")
        if request.headers.get("Sec-Fetch-Site", "same-origin") not in ("same-origin", "none"):
            # A browser loading this view's data into another site's page (a script or image tag).
            return _error(403, "requests from another site are refused")
        role = doors.role(_token(request))
        if role is None:
            return _error(401, "this view needs its token: open the URL tsotan printed, or send "
                               "'Authorization: Bearer TOKEN'")
        request[ROLE] = role
        response = await handler(request)
        if request.query.get("token") and request.path == "/":
            # The page's own later requests (files, API, /ws) carry the token as a same-site cookie.
            response.set_cookie(COOKIE, request.query["token"], httponly=True, samesite="Strict", path="/")
        return response
    return guard


@web.middleware
async def errors_middleware(request: web.Request, handler):
    """4xx, never 500: whatever a request makes a handler raise is its fault, said in one line."""
    try:
        return await handler(request)
    except web.HTTPException:
        raise
    except (asyncio.CancelledError, ConnectionResetError):
        raise
    except Exception as error:   # noqa: BLE001 - one line, never a traceback (docstring)
        log.warning("%s %s: %s", request.method, request.rel_url.path[:200], type(error).__name__)
        return _error(400, f"bad request ({type(error).__name__})")


def may_write(request: web.Request) -> bool:
    return request.get(ROLE) == WRITE


class _QuietServerLog(logging.Filter):
    """aiohttp logs a malformed request with its traceback: keep its one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info:
            error = record.exc_info[1]
            # aiohttp's parse errors quote the bad line over several lines: one line of words.
            said = " ".join(str(error).split())
            record.msg, record.args = f"{record.getMessage()}: {type(error).__name__}: {said}"[:300], ()
            record.exc_info, record.exc_text = None, None
        return True


def quiet_aiohttp_logs() -> None:
    for name in ("aiohttp.server", "aiohttp.web", "aiohttp.access"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _QuietServerLog) for f in logger.filters):
            logger.addFilter(_QuietServerLog())


class _GuardedHandler(RequestHandler):
    """aiohttp's handler, closing a connection whose first request's headers are not in within
    `HEADER_TIMEOUT_S` (aiohttp has no such timeout of its own)."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        super().connection_made(transport)
        self._tail = b""
        self._deadline = asyncio.get_event_loop().call_later(HEADER_TIMEOUT_S, self._too_slow, transport)

    def data_received(self, data: bytes) -> None:
        if self._deadline is not None:
            seen = self._tail + data
            if b"\r\n\r\n" in seen:
                self._deadline.cancel()
                self._deadline = None
            self._tail = seen[-3:]
        super().data_received(data)

    def _too_slow(self, transport: asyncio.BaseTransport) -> None:
        self._deadline = None
        transport.close()

    def connection_lost(self, exc: BaseException | None) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None
        super().connection_lost(exc)


class GuardedSite(web.TCPSite):
    """A TCP site whose connections are `_GuardedHandler`s."""

    async def start(self) -> None:
        await web.BaseSite.start(self)
        loop = asyncio.get_event_loop()
        server = self._runner.server
        kwargs = dict(server._kwargs)

        def factory() -> _GuardedHandler:
            return _GuardedHandler(server, loop=loop, **kwargs)

        self._server = await loop.create_server(factory, self._host, self._port, backlog=self._backlog,
                                                reuse_address=self._reuse_address, reuse_port=self._reuse_port)
