"""Security: missions isolated by key prefix, no pickle, size limits on every listener, and a mission
over Zenoh TLS with user/password authentication (certificates made in the test)."""

from __future__ import annotations

import datetime
import ipaddress
import json
import re
import socket
import time
from pathlib import Path

import msgpack
import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from agents.robot import agent_command
from tsotan_dist.config import load_config
from tsotan_dist.keys import MissionKeys
from tsotan_dist.maps import GridMap
from tsotan_dist.mission import build_mission
from tsotan_dist.protocol import (MAX_PAYLOAD_BYTES, MESSAGE_TYPES, MSGPACK, ClockTick, CostQuery, ProtocolError,
                                  RobotHello, RobotState, TaskReply, TaskSubmit)
from tsotan_dist.transport import CoordinatorBus
from tsotan_dist.transport.sessions import SessionOptions, client_config, hub_config, open_session
from tsotan_dist.transport.submissions import SubmissionService

from launching import REPO, wait_for_line
from robustness_support import mission_toml

OVERSIZED = b"\x00" * (MAX_PAYLOAD_BYTES + 1)
OPEN = GridMap.from_ascii("""
    ......
    ......
""")


def test_no_pickle_anywhere_in_the_code():
    unsafe = re.compile(r"^\s*(import|from)\s+(pickle|cPickle|_pickle|dill|cloudpickle|shelve|marshal|jsonpickle)\b"
                        r"|allow_pickle\s*=\s*True|\bpickle\.loads?\(", re.MULTILINE)
    files = [p for folder in ("tsotan_dist", "coordinator", "agents") for p in (REPO / folder).rglob("*.py")]
    assert len(files) > 20
    offenders = [str(p.relative_to(REPO)) for p in files if unsafe.search(p.read_text(encoding="utf-8"))]
    assert offenders == []


@pytest.mark.parametrize("kind", sorted(MESSAGE_TYPES))
def test_every_message_type_refuses_an_oversized_payload(kind):
    with pytest.raises(ProtocolError, match="larger than"):
        MESSAGE_TYPES[kind].decode(OVERSIZED)
    with pytest.raises(ProtocolError, match="larger than"):
        MESSAGE_TYPES[kind].decode(OVERSIZED, "application/json")


def test_an_agent_reads_its_cost_request_with_the_same_limit():
    with pytest.raises(ProtocolError, match="larger than"):
        CostQuery.decode_for(OVERSIZED, "r0")


# -- over the bus -----------------------------------------------------------------------------
@pytest.fixture
def hub(endpoint):
    with open_session(hub_config([endpoint], SessionOptions())) as session:
        yield session


@pytest.fixture
def sessions(hub, endpoint):
    """Client sessions on the hub, opened on demand and all closed at the end."""
    opened = []

    def open_client():
        context = open_session(client_config([endpoint], SessionOptions()))
        opened.append(context)
        return context.__enter__()

    try:
        yield open_client
    finally:
        for context in reversed(opened):
            context.__exit__(None, None, None)


def submit(session, keys: MissionKeys, payload: bytes) -> list[TaskReply]:
    replies = session.get(keys.tasks_submit, payload=payload, encoding=zenoh.Encoding(MSGPACK), timeout=5.0)
    return [TaskReply.decode(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]


def test_two_missions_on_one_hub_do_not_see_each_others_tasks(hub, sessions):
    alpha, beta = MissionKeys("alpha"), MissionKeys("beta")
    services = {}
    for keys in (alpha, beta):
        services[keys.mission] = SubmissionService(OPEN, lambda cell: True).serve(sessions(), keys)
    heard = {"alpha": [], "beta": []}
    listener = sessions()
    for keys in (alpha, beta):
        listener.declare_subscriber(f"tsotan/{keys.mission}/**",
                                    lambda sample, m=keys.mission: heard[m].append(str(sample.key_expr)))
    generator = sessions()
    replies = submit(generator, alpha, TaskSubmit(3, 1, "a-task").encode())
    assert [r.status for r in replies] == ["accepted"]          # one coordinator answered: alpha's
    time.sleep(0.3)
    assert services["alpha"].accepted.get_nowait().task_id == "a-task"
    assert services["beta"].accepted.empty()
    assert heard["alpha"] and all(key.startswith("tsotan/alpha/") for key in heard["alpha"])
    assert heard["beta"] == []
    # The same id in the other mission is a task of its own there, not a clash.
    assert [r.status for r in submit(generator, beta, TaskSubmit(0, 0, "a-task").encode())] == ["accepted"]
    for service in services.values():
        service.close()


def test_an_oversized_submission_is_rejected_and_the_service_goes_on(hub, sessions):
    keys = MissionKeys("big")
    service = SubmissionService(OPEN, lambda cell: True).serve(sessions(), keys)
    generator = sessions()
    [huge] = submit(generator, keys, OVERSIZED)
    assert huge.status == "rejected" and "larger than" in huge.reason
    generator.put(keys.tasks_submit, OVERSIZED)                 # a put too: dropped, nothing queued
    [normal] = submit(generator, keys, TaskSubmit(1, 1).encode())
    assert normal.status == "accepted"
    assert service.accepted.get_nowait().cell == (1, 1) and service.accepted.empty()
    service.close()


def test_the_coordinator_drops_oversized_reports_and_hellos(hub, sessions):
    keys = MissionKeys("reports")
    hellos = []
    bus = CoordinatorBus(hub, keys, on_hello=hellos.append)
    agent = sessions()
    agent.put(keys.agent_state("r0"), OVERSIZED)
    agent.put(keys.agent_hello("r0"), OVERSIZED)
    # Awaited, not timed: on a busy machine one put can take longer than any fixed wait, so the state is
    # put again each second until it arrives (the verdict: the oversized ones are dropped, it is not).
    got, deadline = {}, time.monotonic() + 120
    while "r0" not in got:
        assert time.monotonic() < deadline, "the well-formed state never reached the coordinator"
        agent.put(keys.agent_state("r0"), RobotState("r0", 3, (1, 1)).encode())
        got = bus.wait_states(3, ["r0"], timeout=1.0)
    assert got["r0"].cell == (1, 1)
    assert hellos == []
    bus.close()


@pytest.mark.zenoh
def test_an_agent_drops_oversized_messages_on_every_listener_and_keeps_working(launcher, endpoint, mission, tmp_path,
                                                                                 hub):
    keys = MissionKeys(mission)
    config = tmp_path / "m.toml"
    config.write_text(mission_toml(robots=1, size=14))
    robot = build_mission(load_config(config)).robots[0]
    states = []
    hub.declare_subscriber(keys.agent_state(robot.id), lambda s: states.append(RobotState.decode(s.payload.to_bytes())))
    agent = launcher("agent", *agent_command(mission, robot, [endpoint], generator={
        "family": "random", "width": 14, "height": 14, "obstacle_density": 0.15, "seed": 2})[3:])
    deadline = time.monotonic() + 20
    while not [r for r in hub.liveliness().get(keys.alive(robot.id), timeout=1.0) if r.ok]:
        assert time.monotonic() < deadline and agent.poll() is None, "the agent never came up"
    for key in (keys.agent_plan(robot.id), keys.clock, keys.occupied, keys.control):
        hub.put(key, OVERSIZED, congestion_control=zenoh.CongestionControl.BLOCK)
    errors = [r.err.payload.to_string() for r in hub.get(keys.agent_cost(robot.id), payload=OVERSIZED, timeout=5.0)
              if r.err is not None]
    assert errors and "larger than" in errors[0]
    [hello] = [RobotHello.decode(r.ok.payload.to_bytes()) for r in hub.get(keys.agent_hello(robot.id), timeout=5.0)
               if r.ok is not None]
    assert hello.robot_id == robot.id
    hub.put(keys.clock, ClockTick(1, "run-a").encode(), encoding=zenoh.Encoding(MSGPACK))   # binds it to run-a
    deadline = time.monotonic() + 10
    while not states and time.monotonic() < deadline:
        time.sleep(0.05)
    assert states and states[-1].t == 1 and agent.poll() is None


# -- TLS and user/password authentication --------------------------------------------------------
def _key():
    return ec.generate_private_key(ec.SECP256R1())


def _pem(path: Path, obj) -> Path:
    if isinstance(obj, x509.Certificate):
        path.write_bytes(obj.public_bytes(serialization.Encoding.PEM))
    else:
        path.write_bytes(obj.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    return path


def make_certificates(folder: Path) -> dict[str, Path]:
    """A throw-away CA and a server certificate for 127.0.0.1 / localhost, signed by it."""
    now = datetime.datetime.now(datetime.timezone.utc)
    valid = dict(not_valid_before=now - datetime.timedelta(minutes=5), not_valid_after=now + datetime.timedelta(hours=2))
    ca_key, server_key = _key(), _key()
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "tsotan test CA")])
    ca = (x509.CertificateBuilder(subject_name=ca_name, issuer_name=ca_name, public_key=ca_key.public_key(),
                                  serial_number=x509.random_serial_number(), **valid)
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    server = (x509.CertificateBuilder(subject_name=x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")]),
                                      issuer_name=ca_name, public_key=server_key.public_key(),
                                      serial_number=x509.random_serial_number(), **valid)
              .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                          x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                             critical=False)
              .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
              .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
              .sign(ca_key, hashes.SHA256()))
    other_key = _key()
    stranger = (x509.CertificateBuilder(subject_name=ca_name, issuer_name=ca_name, public_key=other_key.public_key(),
                                        serial_number=x509.random_serial_number(), **valid)
                .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
                .sign(other_key, hashes.SHA256()))
    return {"ca": _pem(folder / "ca.pem", ca), "cert": _pem(folder / "server.pem", server),
            "key": _pem(folder / "server-key.pem", server_key), "other_ca": _pem(folder / "other-ca.pem", stranger)}


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def client_json5(folder: Path, name: str, *, ca: Path | None, user: str | None, password: str | None,
                 timeout_ms: int = 3000) -> Path:
    usrpwd = {"user": user, "password": password} if user is not None else {}
    config = {"scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
              "connect": {"timeout_ms": timeout_ms, "retry": {"period_init_ms": 100, "period_max_ms": 500}},
              "transport": {"link": {"tx": {"lease": 1000, "keep_alive": 4},
                                     "tls": {"root_ca_certificate": str(ca)} if ca is not None else {}},
                            "auth": {"usrpwd": usrpwd}}}
    path = folder / f"{name}.json5"
    path.write_text(json.dumps(config, indent=2))
    return path


@pytest.fixture
def secured(tmp_path):
    """Certificates, a user dictionary, the hub's config and one client config per kind of client."""
    files = make_certificates(tmp_path)
    users = tmp_path / "users.txt"
    users.write_text("robot:correct-horse\noperator:battery-staple\n")
    hub = {"scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
           "transport": {"link": {"tx": {"lease": 1000, "keep_alive": 4},
                                  "tls": {"listen_certificate": str(files["cert"]),
                                          "listen_private_key": str(files["key"])}},
                         "auth": {"usrpwd": {"dictionary_file": str(users)}}}}
    (tmp_path / "hub.json5").write_text(json.dumps(hub, indent=2))
    return {
        "hub": tmp_path / "hub.json5",
        "endpoint": f"tls/127.0.0.1:{free_port()}",
        "robot": client_json5(tmp_path, "robot", ca=files["ca"], user="robot", password="correct-horse"),
        "operator": client_json5(tmp_path, "operator", ca=files["ca"], user="operator", password="battery-staple"),
        "no_credentials": client_json5(tmp_path, "anonymous", ca=files["ca"], user=None, password=None, timeout_ms=1000),
        "wrong_password": client_json5(tmp_path, "guess", ca=files["ca"], user="operator", password="guess", timeout_ms=1000),
        "no_ca": client_json5(tmp_path, "no-ca", ca=None, user="operator", password="battery-staple", timeout_ms=1000),
        "wrong_ca": client_json5(tmp_path, "wrong-ca", ca=files["other_ca"], user="operator",
                                 password="battery-staple", timeout_ms=1000),
    }


def open_with(config: Path, endpoint: str):
    return open_session(client_config([endpoint], SessionOptions(config_file=str(config))))


@pytest.mark.zenoh
def test_a_mission_over_tls_with_passwords_admits_only_authorised_clients(launcher, mission, secured, tmp_path):
    config = tmp_path / "mission.toml"
    config.write_text(mission_toml(robots=2, initial=3, queued=4, probability=0.1, tick_s=0.15))
    setup = build_mission(load_config(config))
    endpoint = secured["endpoint"]
    out = tmp_path / "result.json"
    coordinator = launcher("coordinator", str(config), "--listen", endpoint, "--zenoh-config", str(secured["hub"]), "--insecure",
                           "--mission", mission, "--out", str(out), "--no-journal", "--agent-wait", "30")
    wait_for_line(coordinator.stdout, "waiting for")
    for robot in setup.robots:
        launcher("agent", *agent_command(mission, robot, [endpoint], generator={
            "family": "random", "width": 14, "height": 14, "obstacle_density": 0.15, "seed": 2},
            extra=["--config", str(secured["robot"])])[3:])
    wait_for_line(coordinator.stdout, "robots are up")
    keys = MissionKeys(mission)
    # The authorised operator sees plans and gets a task accepted.
    free = setup.grid.free_cells()[-1]
    plans = []
    with open_with(secured["operator"], endpoint) as operator:
        operator.declare_subscriber(f"tsotan/{mission}/agents/*/plan", lambda sample: plans.append(sample))
        replies = [TaskReply.decode(r.ok.payload.to_bytes()) for r in operator.get(
            keys.tasks_submit, payload=TaskSubmit(*free, "tls-task").encode(), encoding=zenoh.Encoding(MSGPACK),
            timeout=5.0) if r.ok is not None]
        assert [r.status for r in replies] == ["accepted"]
        deadline = time.monotonic() + 15
        while not plans and time.monotonic() < deadline:
            time.sleep(0.05)
        assert plans and msgpack.unpackb(plans[0].payload.to_bytes())["type"] == "plan"
    # Outsiders cannot even open a session (so neither submit nor listen): no credentials, a wrong
    # password, no CA, another CA.
    for outsider in ("no_credentials", "wrong_password", "no_ca", "wrong_ca"):
        with pytest.raises(zenoh.ZError):
            with open_with(secured[outsider], endpoint):
                pass
    refused = launcher("submit", "--mission", mission, "--connect", endpoint, "--config",
                       str(secured["no_credentials"]), *map(str, free))
    _, stderr = refused.communicate(timeout=30)
    assert refused.returncode != 0 and "refused the login" in stderr and len(stderr.strip().splitlines()) == 1
    assert coordinator.poll() is None, "the mission ended before the outsiders were tried"
    stdout, stderr = coordinator.communicate(timeout=60)
    assert coordinator.returncode == 0, stderr
    result = json.loads(out.read_text())
    task = next(t for t in result["tasks"] if t["id"] == "tls-task")
    assert result["completed"] and task["status"] == "completed"
