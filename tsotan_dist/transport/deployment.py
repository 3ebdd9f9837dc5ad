"""A mission's credential files for a deployment, made in one go (``tsotan credentials``, ``tsotan launch``).

One call writes, owner-only (0600), everything a secured mission needs:

| file | holds | goes to |
| --- | --- | --- |
| ``secrets.json`` + ``users.txt`` | every role's secret; Zenoh's ``user:password`` dictionary | the hub only (``tsotan coordinator --credentials``) |
| ``robot-<id>.json`` | that robot's secret alone (and the CA to trust, the hub's endpoint) | that robot's host (``tsotan agent --credentials``) |
| ``submitter.json5``, ``viewer.json5`` | a complete Zenoh client config: endpoint, user, password, CA | task generators; live displays |
| ``hub.pem``, ``hub-key.pem``, ``ca.pem`` (with TLS) | the hub's certificate and key; the CA's certificate | the hub; anyone checking by hand |

`CredentialFiles` says where the files go: in a folder of their own (``tsotan
credentials --out DIR``: ``DIR/secrets.json``, ...) or beside a result
(``tsotan launch``: ``RESULT.secrets.json``, ``RESULT.robot-r0.json``, ...).
A robot's host then holds only its own secret: a stolen robot host gives its
thief that robot's reach and no more (docs/security.md). The CA's key is never
written: nobody can sign another hub for the mission afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from .access import (SUBMITTER, VIEWER, CredentialsError, MissionCredentials, write_private, robot_user,
                     write_client_config)
from .sessions import check_endpoints


@dataclass(frozen=True)
class CredentialFiles:
    """Where one mission's credential files go: ``folder/<prefix><name>``."""

    folder: Path
    prefix: str = ""

    @classmethod
    def beside(cls, result: Path) -> CredentialFiles:
        """Beside a result file ``RESULT.json``: ``RESULT.secrets.json``, ``RESULT.robot-r0.json``, ..."""
        result = Path(result)
        return cls(result.parent, f"{result.stem}.")

    def path(self, name: str) -> Path:
        return Path(self.folder) / f"{self.prefix}{name}"

    @property
    def secrets(self) -> Path:
        return self.path("secrets.json")

    @property
    def users(self) -> Path:
        return self.path("users.txt")

    def robot(self, robot_id: str) -> Path:
        return self.path(f"{robot_user(robot_id)}.json")

    @property
    def submitter(self) -> Path:
        return self.path("submitter.json5")

    @property
    def viewer(self) -> Path:
        return self.path("viewer.json5")

    @property
    def ca(self) -> Path:
        return self.path("ca.pem")

    @property
    def hub_certificate(self) -> Path:
        return self.path("hub.pem")

    @property
    def hub_key(self) -> Path:
        return self.path("hub-key.pem")

    def all(self, robot_ids: Iterable[str], tls: bool) -> list[Path]:
        files = [self.secrets, self.users, *(self.robot(r) for r in robot_ids), self.submitter, self.viewer]
        return files + ([self.ca, self.hub_certificate, self.hub_key] if tls else [])


def credential_files(credentials: str | Path) -> CredentialFiles:
    """The layout of the files around a hub's credentials: a folder, or ``RESULT.secrets.json``."""
    path = Path(credentials)
    if path.is_dir():
        return CredentialFiles(path)
    return CredentialFiles(path.parent, path.name.removesuffix("secrets.json"))


def hub_endpoint(hub: str, tls: bool) -> str:
    """The hub's public endpoint: ``HOST:PORT`` gets the scheme (``tls/`` with TLS, else ``tcp/``)."""
    if "/" not in hub:
        hub = f"{'tls' if tls else 'tcp'}/{hub}"
    [endpoint] = check_endpoints([hub], "--hub")
    scheme, _, address = endpoint.partition("/")
    if tls and scheme != "tls":
        raise CredentialsError(f"--tls needs a tls/ hub endpoint, got {endpoint}")
    if not tls and scheme == "tls":
        raise CredentialsError(f"the hub endpoint {endpoint} is TLS: add --tls (and --names) to make its certificate")
    if ":" not in address:
        raise CredentialsError(f"the hub endpoint {endpoint} needs a port")
    return endpoint


def endpoint_host(endpoint: str) -> str:
    """The host part of ``scheme/host:port`` (brackets of an IPv6 address removed)."""
    address = endpoint.partition("/")[2].split("#")[0].split("?")[0]
    return address.rpartition(":")[0].strip("[]")


def write_credentials(files: CredentialFiles, mission: str, robot_ids: Sequence[str], hub: str, *,
                      lease_ms: int = 1000, tls_names: Sequence[str] | None = None, force: bool = False,
                      client_endpoint: str | None = None, check_scheme: bool = True) -> MissionCredentials:
    """Make and write a mission's credentials (module docstring); the hub's `MissionCredentials`.

    `hub` is the endpoint clients reach the hub on (its scheme decides TLS: ``tls/`` needs `tls_names`,
    the names its certificate is valid for; the endpoint's host is always one of them);
    `client_endpoint` overrides it in the client files (a launcher's agents on loopback). Existing files
    are kept unless `force`. Without `check_scheme`, any endpoint goes (a launch on a hub whose TLS its
    own --zenoh-config sets up).
    """
    tls = tls_names is not None
    hub = hub_endpoint(hub, tls) if check_scheme else check_endpoints([hub], "--listen")[0]
    robot_ids = list(robot_ids)
    if len(set(robot_ids)) != len(robot_ids):
        raise CredentialsError("robot ids must be unique")
    present = [path for path in files.all(robot_ids, tls) if path.exists()]
    if present and not force:
        raise CredentialsError(f"{present[0]} exists already (and {len(present) - 1} more of the mission's "
                               f"files): pass --force to replace them")
    credentials = MissionCredentials.generate(mission, robot_ids)
    if tls:
        from .certificates import make_hub_certificates
        made = make_hub_certificates([endpoint_host(hub), *tls_names], mission)
        write_private(files.ca, made.ca)
        write_private(files.hub_certificate, made.certificate)
        write_private(files.hub_key, made.private_key)
        credentials = MissionCredentials(mission, credentials.passwords, hub=hub, ca_pem=made.ca,
                                         certificate=files.hub_certificate.resolve(),
                                         private_key=files.hub_key.resolve())
    else:
        credentials = MissionCredentials(mission, credentials.passwords, hub=hub)
    credentials = credentials.write(files.secrets)
    for robot_id in robot_ids:
        credentials.only(robot_user(robot_id)).write_alone(files.robot(robot_id))
    connect = client_endpoint or hub
    for role, path in ((SUBMITTER, files.submitter), (VIEWER, files.viewer)):
        write_client_config(path, connect, role, credentials.password(role), lease_ms, credentials.ca_pem)
    return credentials
