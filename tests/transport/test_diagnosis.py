"""A refused login, a denied key, an unreachable hub and a missing coordinator are four different one-line
errors, without Zenoh's log lines or Rust paths (tsotan_dist/transport/diagnosis.py, `tsotan submit`)."""

import json

import pytest

from tsotan_dist.cli import main as cli_main
from tsotan_dist.protocol import MissionInfo
from tsotan_dist.transport import CoordinatorBus
from tsotan_dist.transport.deployment import CredentialFiles, write_credentials
from tsotan_dist.transport.sessions import SessionOptions, hub_config, open_session
from tsotan_dist.transport.submissions import SubmissionService
from transport_support import TINY


@pytest.fixture
def creds(tmp_path, keys, endpoint):
    files = CredentialFiles(tmp_path / "creds")
    write_credentials(files, keys.mission, ["r0"], endpoint, check_scheme=False)
    return files


@pytest.fixture
def coordinator_hub(endpoint, keys, creds):
    """A secured hub that answers like a coordinator: the mission's description and submissions."""
    with open_session(hub_config([endpoint], SessionOptions(credentials=str(creds.folder)))) as hub:
        bus = CoordinatorBus(hub, keys)
        bus.serve_mission_info(MissionInfo(keys.mission, TINY.rows, 1.5, "tsotan", 5, 2))
        service = SubmissionService(TINY, lambda cell: True).serve(hub, keys)
        yield hub
        service.close()
        bus.close()


def submit(capfd, keys, config, *more) -> tuple[int, str]:
    code = cli_main(["submit", "--mission", keys.mission, "--config", str(config), "--timeout", "1", *more, "0", "0"])
    out, err = capfd.readouterr()
    # Nothing from Zenoh itself: no log line, no Rust source path, one line of ours.
    assert ".rs:" not in out + err and "ERROR" not in out + err and "zenoh::" not in out + err
    return code, err.strip()


def wrong_password(creds, tmp_path):
    config = json.loads(creds.submitter.read_text())
    config["transport"]["auth"]["usrpwd"]["password"] = "guess"
    config["connect"]["timeout_ms"] = 500
    path = tmp_path / "guess.json5"
    path.write_text(json.dumps(config))
    return path


@pytest.mark.zenoh
def test_the_submitter_gets_its_task_in(coordinator_hub, creds, keys, capfd):
    code, _ = submit(capfd, keys, creds.submitter)
    assert code == 0


@pytest.mark.zenoh
def test_a_refused_login_says_so(coordinator_hub, creds, keys, capfd, tmp_path):
    code, err = submit(capfd, keys, wrong_password(creds, tmp_path))
    assert code == 2 and len(err.splitlines()) == 1 and "refused the login of user 'submitter'" in err


@pytest.mark.zenoh
def test_a_denied_key_says_so(coordinator_hub, creds, keys, capfd):
    code, err = submit(capfd, keys, creds.viewer)     # the viewer may read, not submit
    assert code == 2 and len(err.splitlines()) == 1 and "does not let this credential submit" in err


@pytest.mark.zenoh
def test_an_unreachable_hub_says_so(creds, keys, capfd):
    config = json.loads(creds.submitter.read_text())
    config["connect"]["timeout_ms"] = 300
    creds.submitter.write_text(json.dumps(config))
    code, err = submit(capfd, keys, creds.submitter)    # nobody listens on the endpoint
    assert code == 2 and len(err.splitlines()) == 1 and "nothing accepts connections there" in err


@pytest.mark.zenoh
def test_a_hub_without_the_missions_coordinator_says_so(endpoint, keys, capfd):
    with open_session(hub_config([endpoint], SessionOptions())):
        code = cli_main(["submit", "--mission", keys.mission, "--connect", endpoint, "--timeout", "0.5", "0", "0"])
    err = capfd.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and f"no coordinator of mission '{keys.mission}'" in err


@pytest.mark.zenoh
def test_an_agent_refused_by_the_hub_stops_with_one_line(coordinator_hub, creds, keys, endpoint, tmp_path):
    import subprocess
    import sys

    from transport_support import REPO, python_env

    stolen = json.loads(creds.robot("r0").read_text())
    stolen["users"]["robot-r0"] = "guess"
    (tmp_path / "guess.json").write_text(json.dumps(stolen))
    agent = subprocess.run([sys.executable, "-m", "tsotan_dist", "agent", "--mission", keys.mission, "--id", "r0",
                            "--generator", "random", "--width", "8", "--height", "8", "--start", "0", "0",
                            "--connect", endpoint, "--credentials", str(tmp_path / "guess.json"),
                            "--connect-timeout-ms", "500"], cwd=REPO, env=python_env(), capture_output=True,
                           text=True, timeout=60)
    lines = (agent.stdout + agent.stderr).strip().splitlines()
    assert agent.returncode == 2 and len(lines) == 1 and "refused the login of user 'robot-r0'" in lines[0], lines
