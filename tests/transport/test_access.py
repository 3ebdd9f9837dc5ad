"""Per-mission credentials and the hub's access rules (tsotan_dist/transport/access.py)."""

import json
import stat
import time

import pytest
import zenoh

from tsotan_dist.keys import MissionKeys
from tsotan_dist.transport.access import (SUBMITTER, VIEWER, CredentialsError, MissionCredentials, robot_user,
                                          write_client_config)
from tsotan_dist.transport.sessions import SessionOptions, client_config, hub_config, open_session


@pytest.fixture
def secrets_file(tmp_path, keys):
    path = tmp_path / "m.secrets.json"
    MissionCredentials.generate(keys.mission, ["r0", "r1"]).write(path)
    return path


def test_credentials_are_one_secret_per_role_in_owner_only_files(secrets_file, keys):
    credentials = MissionCredentials.read(secrets_file)
    assert sorted(credentials.passwords) == ["robot-r0", "robot-r1", SUBMITTER, VIEWER]
    assert len(set(credentials.passwords.values())) == 4 and credentials.robot_ids == ["r0", "r1"]
    assert credentials.dictionary == secrets_file.with_name("m.users.txt").resolve()
    for path in (secrets_file, credentials.dictionary):
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    lines = credentials.dictionary.read_text().splitlines()
    assert f"robot-r0:{credentials.password('robot-r0')}" in lines
    with pytest.raises(CredentialsError, match="no user"):
        credentials.password("robot-r9")
    with pytest.raises(CredentialsError, match="cannot read"):
        MissionCredentials.read(secrets_file.with_name("missing.json"))


def test_a_client_config_is_plain_zenoh_and_private(tmp_path):
    path = write_client_config(tmp_path / "s.json5", "tcp/127.0.0.1:7447", SUBMITTER, "pw")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    config = zenoh.Config.from_file(str(path))
    assert json.loads(config.get_json("transport/auth/usrpwd/user")) == SUBMITTER
    assert json.loads(config.get_json("mode")) == "client"


@pytest.mark.zenoh
def test_the_hub_admits_only_credentials_and_each_role_only_writes_its_keys(endpoint, keys, secrets_file):
    secured = SessionOptions(credentials=str(secrets_file))
    heard = []
    with open_session(hub_config([endpoint], secured)) as hub:
        hub.declare_subscriber(keys.everything, lambda s: heard.append(str(s.key_expr).split("/", 2)[2]))
        with pytest.raises(zenoh.ZError):
            with open_session(client_config([endpoint], SessionOptions(connect_timeout_ms=500))):
                pass
        robot = SessionOptions(credentials=str(secrets_file), user=robot_user("r0"))
        submitter = SessionOptions(credentials=str(secrets_file), user=SUBMITTER)
        with open_session(client_config([endpoint], robot)) as r0, \
                open_session(client_config([endpoint], submitter)) as outsider:
            time.sleep(0.3)
            r0.put(keys.agent_state("r0"), b"own report")
            for key in (keys.agent_state("r1"), keys.clock, keys.control, keys.agent_plan("r0"), keys.tasks_events):
                r0.put(key, b"forged by r0")
            for key in (keys.tasks_submit, keys.clock, keys.occupied, keys.agent_state("r0")):
                outsider.put(key, b"forged by the submitter")
            # Tokens: r0 may hold its own only; a submitter none (a forged token would hide a death).
            tokens = [r0.liveliness().declare_token(keys.alive("r0")), r0.liveliness().declare_token(keys.alive("r1")),
                      outsider.liveliness().declare_token(keys.alive("r1"))]
            deadline = time.monotonic() + 5
            while "agents/r0/state" not in heard and time.monotonic() < deadline:
                time.sleep(0.02)
            time.sleep(0.3)
            alive = {str(r.ok.key_expr) for r in hub.liveliness().get(keys.all_alive, timeout=1.0) if r.ok}
            for token in tokens:
                token.undeclare()
    assert heard == ["agents/r0/state"]
    assert alive == {keys.alive("r0")}


def test_rules_cover_every_robot_and_deny_by_default(keys):
    from tsotan_dist.transport.access import access_rules
    rules = access_rules(MissionKeys(keys.mission), ["r0", "r7"])
    assert rules["default_permission"] == "deny"
    users = sorted(u for subject in rules["subjects"] for u in subject["usernames"])
    assert users == ["robot-r0", "robot-r7", SUBMITTER, VIEWER]
    writes = {rule["id"]: rule["key_exprs"] for rule in rules["rules"] if rule["messages"] == ["put"]
              and rule["flows"] == ["ingress"]}
    assert writes == {"robot-r0-writes": [keys.agent_state("r0"), keys.agent_hello("r0")],
                      "robot-r7-writes": [keys.agent_state("r7"), keys.agent_hello("r7")]}


@pytest.mark.zenoh
def test_a_viewer_hears_everything_and_its_tokens_but_writes_nothing(endpoint, keys, secrets_file):
    secured = SessionOptions(credentials=str(secrets_file))
    heard, alive, at_hub = [], [], []
    with open_session(hub_config([endpoint], secured)) as hub:
        hub.declare_subscriber(keys.clock, lambda s: at_hub.append(s.payload.to_bytes()))
        viewer = SessionOptions(credentials=str(secrets_file), user=VIEWER)
        robot = SessionOptions(credentials=str(secrets_file), user=robot_user("r1"))
        with open_session(client_config([endpoint], viewer)) as view, \
                open_session(client_config([endpoint], robot)) as r1:
            view.declare_subscriber(keys.everything, lambda s: heard.append(str(s.key_expr)))
            view.liveliness().declare_subscriber(keys.all_alive, lambda s: alive.append(str(s.key_expr)),
                                                 history=True)
            token = r1.liveliness().declare_token(keys.alive("r1"))
            time.sleep(0.3)
            hub.put(keys.clock, b"tick")
            r1.put(keys.agent_state("r1"), b"report")
            view.put(keys.clock, b"forged by the viewer")
            deadline = time.monotonic() + 5
            while (len(heard) < 2 or not alive) and time.monotonic() < deadline:
                time.sleep(0.02)
            time.sleep(0.3)
            token.undeclare()
    # (The viewer's own put reaches its own subscriber inside its session, never the hub.)
    assert set(heard) == {keys.agent_state("r1"), keys.clock} and set(alive) == {keys.alive("r1")}
    assert at_hub == [b"tick"]


@pytest.mark.zenoh
def test_a_robot_hears_task_events_and_the_keys_it_needs_but_no_other_robot_s_plan(endpoint, keys, secrets_file):
    """Agents compute announced tasks' fields ahead (tsotan_dist.prefetch): robots read tasks/events."""
    secured = SessionOptions(credentials=str(secrets_file))
    heard = []
    with open_session(hub_config([endpoint], secured)) as hub:
        robot = SessionOptions(credentials=str(secrets_file), user=robot_user("r0"))
        with open_session(client_config([endpoint], robot)) as r0:
            for key in (keys.tasks_events, keys.occupied, keys.agent_plan("r1")):
                r0.declare_subscriber(key, lambda s: heard.append(str(s.key_expr)))
            time.sleep(0.3)
            for key in (keys.agent_plan("r1"), keys.tasks_events, keys.occupied):
                hub.put(key, b"from the coordinator")
            deadline = time.monotonic() + 5
            while len(heard) < 2 and time.monotonic() < deadline:
                time.sleep(0.02)
            time.sleep(0.3)
    assert sorted(heard) == sorted([keys.tasks_events, keys.occupied])
