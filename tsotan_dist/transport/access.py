"""Who may do what on a mission's hub: per-mission credentials and Zenoh access control.

`tsotan launch` makes one secret per role (every robot, a submitter, a
viewer) with `MissionCredentials.generate` and writes them, owner-only (0600),
beside the result: ``<result>.secrets.json`` (every role, read by the
coordinator and the agents: never a secret on a command line) and the hub's
``<result>.users.txt`` (Zenoh's ``user:password`` dictionary). Outside
programs get a plain Zenoh JSON5 client config (`write_client_config`):
``<result>.submitter.json5`` and ``<result>.viewer.json5``.

The hub authenticates every session (``transport/auth/usrpwd``) and applies
`access_rules` (``access_control``, default deny) to what flows through it:

* robot ``rX`` (user ``robot-rX``) writes only ``agents/rX/state`` and
  ``agents/rX/hello``, serves only ``agents/rX/cost`` and ``agents/rX/hello``,
  holds only the token ``alive/rX``, hears ``clock``, ``control``,
  ``occupied`` and its own ``agents/rX/plan``, and is asked the cost and hello
  queries;
* ``submitter`` queries ``tasks/submit``, ``tasks/cancel`` and ``mission`` (and gets the replies) and hears
  ``tasks/events`` and ``status``;
* ``viewer`` only reads: it subscribes to every key of the mission and its
  liveliness tokens, and may ask for ``mission`` (the map), ``snapshot`` (the
  whole mission now) and the robots' hellos, as a display that joins late does;
* the coordinator is the hub itself (its own session is not filtered): it
  alone writes ``clock``, ``control``, ``plan``, ``occupied``, ``status``,
  ``events`` and ``tasks/events``, and answers ``tasks/submit``,
  ``tasks/cancel``, ``snapshot`` and ``mission``.

Anything else from an admitted client is dropped by the hub without an error
on the sender's side.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from ..keys import MissionKeys

SUBMITTER = "submitter"
VIEWER = "viewer"
ROBOT_PREFIX = "robot-"
SECRET_BYTES = 24
BOTH = ("ingress", "egress")
SCHEMA = "tsotan.credentials/1"
HUB_FILE = "secrets.json"   # the hub's file in a folder made by `tsotan credentials`


def robot_user(robot_id: str) -> str:
    """The Zenoh user name of a robot's agent (prefixed, so that no robot id can be a role's name)."""
    return f"{ROBOT_PREFIX}{robot_id}"


class CredentialsError(ValueError):
    """A credentials file that is missing, unreadable or lacks a role."""


def write_private(path: Path, text: str) -> Path:
    """Write `text` to `path`, readable and writable by its owner only (created so, never widened)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
        handle.write(text)
    return path


@dataclass(frozen=True)
class MissionCredentials:
    """Secrets of one mission: every role's (the hub's file) or a single role's (a robot's own file).

    A file may also name the hub's public endpoint (``hub``) and carry TLS material: the hub's file names
    its certificate and key files, every file carries the CA certificate its holder trusts (``tls``)."""

    mission: str
    passwords: Mapping[str, str] = field(default_factory=dict)   # user -> secret
    dictionary: Path | None = None                               # the hub's user:password file, once written
    hub: str | None = None                                       # the hub's public endpoint, e.g. tls/host:7447
    ca_pem: str | None = None                                    # the CA certificate (PEM) a client trusts
    certificate: Path | None = None                              # the hub's TLS certificate (PEM file)
    private_key: Path | None = None                              # ... and its key (PEM file)

    @classmethod
    def generate(cls, mission: str, robot_ids: Iterable[str]) -> MissionCredentials:
        MissionKeys(mission)   # a valid name
        users = [robot_user(robot_id) for robot_id in robot_ids] + [SUBMITTER, VIEWER]
        return cls(mission, {user: secrets.token_urlsafe(SECRET_BYTES) for user in users})

    @property
    def robot_ids(self) -> list[str]:
        return sorted(user[len(ROBOT_PREFIX):] for user in self.passwords if user.startswith(ROBOT_PREFIX))

    @property
    def tls(self) -> bool:
        return self.ca_pem is not None or self.certificate is not None

    def password(self, user: str) -> str:
        if user not in self.passwords:
            raise CredentialsError(f"the credentials of mission {self.mission} have no user {user!r}")
        return self.passwords[user]

    def only(self, user: str) -> MissionCredentials:
        """The same mission with `user`'s secret alone (and no hub-side files): what one holder gets."""
        return MissionCredentials(self.mission, {user: self.password(user)}, hub=self.hub, ca_pem=self.ca_pem)

    def to_json(self, folder: Path) -> dict:
        data: dict = {"schema": SCHEMA, "mission": self.mission}
        if self.dictionary is not None:
            data["dictionary"] = _relative(self.dictionary, folder)
        data["users"] = dict(self.passwords)
        if self.hub is not None:
            data["hub"] = self.hub
        tls = {}
        if self.ca_pem is not None:
            tls["ca_pem"] = self.ca_pem
        if self.certificate is not None:
            tls["certificate"] = _relative(self.certificate, folder)
            tls["private_key"] = _relative(self.private_key, folder)
        if tls:
            data["tls"] = tls
        return data

    def write(self, path: Path) -> MissionCredentials:
        """The secrets (JSON) at `path` and the hub's dictionary beside it (``.users.txt``), both 0600."""
        path = Path(path)
        dictionary = path.with_name(path.name.removesuffix("secrets.json") + "users.txt")
        write_private(dictionary, "".join(f"{user}:{secret}\n" for user, secret in self.passwords.items()))
        written = dataclasses.replace(self, dictionary=dictionary.resolve())
        write_private(path, json.dumps(written.to_json(path.parent), indent=1))
        return written

    def write_alone(self, path: Path) -> Path:
        """This file as it is (e.g. one robot's secret alone), 0600."""
        return write_private(Path(path), json.dumps(self.to_json(Path(path).parent), indent=1))

    @classmethod
    def read(cls, path: str | Path) -> MissionCredentials:
        """A credentials file, or the folder `tsotan credentials` wrote (its ``secrets.json``)."""
        path = Path(path)
        if path.is_dir():
            path = path / HUB_FILE
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            users = {str(user): str(secret) for user, secret in data["users"].items()}
            tls = data.get("tls") or {}
            folder = path.parent

            def local(name):
                return None if name is None else (folder / str(name)).resolve()

            return cls(str(data["mission"]), users, local(data.get("dictionary")),
                       None if data.get("hub") is None else str(data["hub"]),
                       None if tls.get("ca_pem") is None else str(tls["ca_pem"]),
                       local(tls.get("certificate")), local(tls.get("private_key")))
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
            raise CredentialsError(f"cannot read the credentials file {path}: {error}") from None


def _relative(path: Path, folder: Path) -> str:
    path = Path(path).resolve()
    try:
        return str(path.relative_to(Path(folder).resolve()))
    except ValueError:
        return str(path)


def _rule(rule_id: str, messages: list[str], key_exprs: list[str], flows=BOTH) -> dict:
    return {"id": rule_id, "messages": messages, "flows": list(flows), "permission": "allow",
            "key_exprs": key_exprs}


def access_rules(keys: MissionKeys, robot_ids: Iterable[str]) -> dict:
    """The hub's ``access_control`` config: default deny, and what each role may do (module docstring)."""
    rules, subjects, policies = [], [], []

    def role(name: str, users: list[str], granted: list[dict]) -> None:
        rules.extend(granted)
        subjects.append({"id": f"{name}-users", "usernames": users})
        policies.append({"id": f"{name}-policy", "rules": [rule["id"] for rule in granted],
                         "subjects": [f"{name}-users"]})

    for robot_id in robot_ids:
        own = [keys.agent_state(robot_id), keys.agent_hello(robot_id)]
        served = [keys.agent_cost(robot_id), keys.agent_hello(robot_id)]
        # Task events: an agent computes announced tasks' fields ahead (submitters hear them too).
        heard = [keys.clock, keys.control, keys.occupied, keys.tasks_events, keys.agent_plan(robot_id)]
        name = robot_user(robot_id)
        role(name, [name], [
            _rule(f"{name}-writes", ["put"], own, ["ingress"]),
            # A publisher sends only once it knows someone subscribes: the hub's wildcard
            # subscriptions must reach the robot.
            _rule(f"{name}-is-listened-to", ["declare_subscriber"], [keys.all_states, keys.all_hellos, *own],
                  ["egress"]),
            _rule(f"{name}-serves", ["declare_queryable", "reply"], served),
            _rule(f"{name}-is-asked", ["query"], [keys.all_costs, keys.all_hellos], ["egress"]),
            _rule(f"{name}-subscribes", ["declare_subscriber"], heard),
            _rule(f"{name}-hears", ["put"], heard, ["egress"]),
            _rule(f"{name}-is-alive", ["liveliness_token"], [keys.alive(robot_id)], ["ingress"]),
            # The mission's description, read-only: lets a client tell a denied key from a missing hub.
            _rule(f"{name}-asks-the-mission", ["query"], [keys.mission_info], ["ingress"]),
            _rule(f"{name}-is-told-the-mission", ["reply"], [keys.mission_info], ["egress"]),
        ])
    listened = [keys.tasks_events, keys.status]
    role(SUBMITTER, [SUBMITTER], [
        _rule("submitter-asks", ["query"], [keys.tasks_submit, keys.tasks_cancel, keys.mission_info], ["ingress"]),
        _rule("submitter-is-answered", ["reply"], [keys.tasks_submit, keys.tasks_cancel, keys.mission_info], ["egress"]),
        _rule("submitter-subscribes", ["declare_subscriber"], listened),
        _rule("submitter-hears", ["put"], listened, ["egress"]),
    ])
    role(VIEWER, [VIEWER], [
        _rule("viewer-subscribes", ["declare_subscriber", "declare_liveliness_subscriber"],
              [keys.everything]),
        _rule("viewer-hears", ["put", "delete", "liveliness_token"], [keys.everything], ["egress"]),
        # A display that joins late asks for the map and the robots once (tsotan view): read-only too.
        _rule("viewer-asks", ["query"], [keys.mission_info, keys.all_hellos, keys.snapshot], ["ingress"]),
        _rule("viewer-is-answered", ["reply"], [keys.mission_info, keys.all_hellos, keys.snapshot], ["egress"]),
    ])
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def write_client_config(path: Path, endpoint: str, user: str, password: str, lease_ms: int = 1000,
                        ca_pem: str | None = None) -> Path:
    """A Zenoh JSON5 client config (endpoint, credential and, for a TLS hub, the CA to trust) that any
    Zenoh client can load as it is; 0600."""
    link: dict = {"tx": {"lease": lease_ms, "keep_alive": 4}}
    if ca_pem is not None:
        link["tls"] = {"root_ca_certificate_base64": pem_base64(ca_pem)}
    config = {
        "mode": "client",
        "connect": {"endpoints": [endpoint], "timeout_ms": 3000,
                    "retry": {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": link, "auth": {"usrpwd": {"user": user, "password": password}}},
    }
    return write_private(Path(path), json.dumps(config, indent=2) + "\n")


def pem_base64(pem: str) -> str:
    """A PEM text as Zenoh's ``*_base64`` TLS settings take it (so that a config file carries it whole)."""
    return base64.b64encode(pem.encode("ascii")).decode("ascii")
