"""Zenoh session configs: the hub (router mode) and its clients (agents, submitters).

The topology is a star: the coordinator's session is the router, everybody
else is a client of it (peers behind a router do not reach each other, so
spokes are clients). Multicast scouting is off unless asked for: two default
configs on one machine find each other and mix missions.

`open_session` is the only way this project opens a session. It closes the
session on exit of its ``with`` block and also registers the close to run
*before* the interpreter joins its threads: a session with a Python callback
owns a non-daemon thread, and a script that ends (or is interrupted) with
such a session open hangs forever otherwise (``atexit`` runs too late).

With a mission's credentials file (`transport.access`), the hub authenticates
every client and applies the mission's access rules, and a client logs in as
its ``user``.
"""

from __future__ import annotations

import contextlib
import json
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
_log_ready = False


@dataclass(frozen=True)
class SessionOptions:
    """What every session of this project can tune; the defaults suit one machine."""

    lease_ms: int = 1000              # a hung peer is dropped after this long
    keep_alive: int = 4               # keep-alives per lease period
    multicast_scouting: bool = False
    connect_timeout_ms: int = 5000    # a client's open() waits this long for its hub (-1: forever)
    retry_initial_ms: int = 100       # reconnection back-off of a client whose hub went away
    retry_max_ms: int = 500
    config_file: str | None = None    # a Zenoh JSON5 file; it then decides everything but mode and endpoints
    credentials: str | None = None    # a mission's secrets file: the hub authenticates and applies access rules
    user: str | None = None           # with `credentials`, the user a client logs in as
    # Zenoh's shared-memory transport (messages >= 3 KiB between processes of one machine). Off: it
    # costs every process a watchdog thread and its pools; a launched 50-robot gather took ~15 % longer
    # with it, and the fleet's summed memory was 2.9 instead of 2.0 GiB.
    shared_memory: bool = False
    # A hub's admission limits (`transport.fleet_scale.hub_limits`; None: Zenoh's own, 1000 sessions and
    # 100 handshakes in progress): a fleet larger than those would have its last robots turned away.
    max_sessions: int | None = None
    accept_pending: int | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.lease_ms, int) and self.lease_ms >= 100):
            raise ValueError(f"lease_ms must be an integer >= 100, got {self.lease_ms!r}")
        if not (isinstance(self.keep_alive, int) and 1 <= self.keep_alive <= 100):
            raise ValueError(f"keep_alive must be an integer in [1, 100], got {self.keep_alive!r}")
        if not (isinstance(self.connect_timeout_ms, int) and self.connect_timeout_ms >= -1):
            raise ValueError(f"connect_timeout_ms must be an integer >= -1, got {self.connect_timeout_ms!r}")
        if not (0 < self.retry_initial_ms <= self.retry_max_ms):
            raise ValueError("retry delays must satisfy 0 < retry_initial_ms <= retry_max_ms")
        if self.config_file is not None:
            read_config_file(self.config_file)       # a bad file is a one-line error now, not a ZError later
        if self.credentials is not None and not Path(self.credentials).exists():
            raise ValueError(f"credentials file not found: {self.credentials}")
        for name in ("max_sessions", "accept_pending"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


_PORTED = ("tcp", "udp", "tls", "quic", "ws")
_SOURCE_LOCATION = re.compile(r" at /\S+?\.rs:\d+\.?")


def check_endpoints(endpoints: Sequence[str], what: str) -> list[str]:
    """Endpoints look like ``tcp/host:port`` (port 0..65535) or ``unixsock-stream/path``."""
    endpoints = list(endpoints)
    for endpoint in endpoints:
        protocol, _, address = str(endpoint).partition("/")
        if not protocol or not address:
            raise ValueError(f"{what} endpoint must look like tcp/127.0.0.1:7447, got {endpoint!r}")
        if protocol in _PORTED:
            port = address.split("#")[0].split("?")[0].rpartition(":")[2]
            if not port.isdigit() or int(port) > 65535:
                raise ValueError(f"{what} endpoint {endpoint!r} needs a port in 0..65535, got {port!r}")
    return endpoints


def local_endpoint(listen: str) -> str:
    """Where a client on this machine connects for a hub listening on `listen`."""
    for wildcard, loopback in (("0.0.0.0", "127.0.0.1"), ("[::]", "[::1]")):
        listen = listen.replace(f"/{wildcard}:", f"/{loopback}:")
    return listen


def zenoh_reason(error: BaseException) -> str:
    """A Zenoh error as one readable line (without the Rust source locations it carries)."""
    text = _SOURCE_LOCATION.sub("", str(error).splitlines()[0] if str(error) else type(error).__name__)
    if "Address already in use" in text:
        return "the address is already in use (another mission's hub?)"
    return text.strip()


_SERDE_MESSAGE = re.compile(r'msg: "(?P<msg>.*)", location: Some\(Location \{ line: (?P<line>\d+), column: (?P<col>\d+)')
_PEST_LOCATION = re.compile(r"-->\s*(?P<line>\d+):(?P<col>\d+)")


def config_file_reason(error: BaseException) -> str:
    """Zenoh's complaint about a config file as one line: what is wrong, and where."""
    text = str(error)
    serde = _SERDE_MESSAGE.search(text)
    if serde:             # a key or a value Zenoh does not know
        return f"line {serde['line']}, column {serde['col']}: {serde['msg']}"
    pest = _PEST_LOCATION.search(text)
    if pest:              # not JSON5 at all: the parser draws the spot over several lines
        lines = [line.strip(" =") for line in text.splitlines() if line.strip().startswith("=")]
        what = _SOURCE_LOCATION.sub("", lines[-1]).strip() if lines else "invalid JSON5"
        return f"line {pest['line']}, column {pest['col']}: {what}"
    return zenoh_reason(error)


def read_config_file(path: str) -> zenoh.Config:
    """A Zenoh JSON5 config file, or a one-line `ValueError` saying why it cannot be used."""
    if not Path(path).is_file():
        raise ValueError(f"Zenoh config file not found: {path}")
    try:
        return zenoh.Config.from_file(path)
    except zenoh.ZError as error:
        raise ValueError(f"Zenoh config file {path}: {config_file_reason(error)}") from None


def _base(options: SessionOptions) -> zenoh.Config:
    if options.config_file is not None:
        return read_config_file(options.config_file)
    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", json.dumps(options.multicast_scouting))
    config.insert_json5("scouting/gossip/enabled", "false")
    config.insert_json5("transport/shared_memory/enabled", json.dumps(bool(options.shared_memory)))
    config.insert_json5("transport/link/tx/lease", str(options.lease_ms))
    config.insert_json5("transport/link/tx/keep_alive", str(options.keep_alive))
    return config


def _secure_hub(config: zenoh.Config, credentials_file: str) -> None:
    from ..keys import MissionKeys
    from .access import CredentialsError, MissionCredentials, access_rules
    credentials = MissionCredentials.read(credentials_file)
    if credentials.dictionary is None:
        raise CredentialsError(f"{credentials_file} holds one role's credential, not the hub's (secrets.json)")
    config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(credentials.dictionary)))
    config.insert_json5("access_control", json.dumps(access_rules(MissionKeys(credentials.mission),
                                                                   credentials.robot_ids)))
    if credentials.certificate is not None:
        config.insert_json5("transport/link/tls/listen_certificate", json.dumps(str(credentials.certificate)))
        config.insert_json5("transport/link/tls/listen_private_key", json.dumps(str(credentials.private_key)))


def _log_in(config: zenoh.Config, credentials_file: str, user: str) -> None:
    from .access import MissionCredentials, pem_base64
    credentials = MissionCredentials.read(credentials_file)
    password = credentials.password(user)
    config.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
    config.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    if credentials.ca_pem is not None:
        config.insert_json5("transport/link/tls/root_ca_certificate_base64", json.dumps(pem_base64(credentials.ca_pem)))


def hub_config(listen: Sequence[str] = (DEFAULT_ENDPOINT,), options: SessionOptions = SessionOptions()) -> zenoh.Config:
    """The coordinator's session: a router that listens on ``listen``."""
    config = _base(options)
    if options.credentials is not None:
        _secure_hub(config, options.credentials)
    config.insert_json5("mode", '"router"')
    for name in ("max_sessions", "accept_pending"):
        if getattr(options, name) is not None:
            config.insert_json5(f"transport/unicast/{name}", str(getattr(options, name)))
    if listen or options.config_file is None:
        config.insert_json5("listen/endpoints", json.dumps(check_endpoints(listen, "listen")))
    if options.config_file is None:
        config.insert_json5("connect/endpoints", "[]")
        if not options.multicast_scouting:
            # open() otherwise waits 500 ms for peers to discover, and nobody can be discovered.
            config.insert_json5("scouting/delay", "0")
    return config


def client_config(connect: Sequence[str] = (DEFAULT_ENDPOINT,), options: SessionOptions = SessionOptions()) -> zenoh.Config:
    """An agent's or submitter's session: a client of the hub at ``connect``."""
    config = _base(options)
    if options.credentials is not None and options.user is not None:
        _log_in(config, options.credentials, options.user)
    config.insert_json5("mode", '"client"')
    if connect or options.config_file is None:
        config.insert_json5("connect/endpoints", json.dumps(check_endpoints(connect, "connect")))
    if options.config_file is None:
        config.insert_json5("listen/endpoints", "[]")
        config.insert_json5("connect/timeout_ms", str(options.connect_timeout_ms))
        config.insert_json5("connect/retry", json.dumps({
            "period_init_ms": options.retry_initial_ms, "period_max_ms": options.retry_max_ms,
            "period_increase_factor": 1.5}))
    return config


def _init_logging() -> None:
    global _log_ready
    if not _log_ready:
        # Zenoh's own log lines (coloured, with Rust paths) only when asked with RUST_LOG: what goes
        # wrong reaches the user as this project's one-line errors (transport.diagnosis).
        zenoh.init_log_from_env_or("off")
        _log_ready = True


def _close_quietly(session: zenoh.Session) -> None:
    with contextlib.suppress(Exception):
        if not session.is_closed():
            session.close()


def open_guarded(config: zenoh.Config) -> zenoh.Session:
    """Open a session whose close also runs before thread joins at interpreter exit; the caller closes it."""
    _init_logging()
    session = zenoh.open(config)
    # Runs before the interpreter joins non-daemon threads (atexit would run after, and hang).
    register = getattr(threading, "_register_atexit", None)
    if register is not None:
        with contextlib.suppress(RuntimeError):
            register(_close_quietly, session)
    return session


@contextlib.contextmanager
def open_session(config: zenoh.Config) -> Iterator[zenoh.Session]:
    """Open a session and close it on exit of the block (and at interpreter exit at the latest)."""
    session = open_guarded(config)
    try:
        yield session
    finally:
        close_session(session)


def close_session(session: zenoh.Session) -> None:
    _close_quietly(session)


def undeclare_all(entities) -> None:
    """Undeclare subscribers, publishers and queryables, in order, whatever each one raises (its
    session may be closed already)."""
    for entity in entities:
        try:
            entity.undeclare()
        except Exception:   # noqa: BLE001
            pass
