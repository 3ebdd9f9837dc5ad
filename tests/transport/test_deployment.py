"""A mission's credential files for a deployment (tsotan_dist/transport/deployment.py, `tsotan credentials`)."""

import json
import stat

import pytest
import zenoh
from cryptography import x509

from tsotan_dist.cli import main as cli_main
from tsotan_dist.transport.access import SUBMITTER, VIEWER, CredentialsError, MissionCredentials, robot_user
from tsotan_dist.transport.deployment import CredentialFiles, credential_files, hub_endpoint, write_credentials
from tsotan_dist.transport.sessions import SessionOptions, client_config, hub_config

ROBOTS = ["r0", "r1", "r2"]


def test_each_robot_file_holds_that_robots_secret_alone(tmp_path):
    files = CredentialFiles(tmp_path / "creds")
    hub = write_credentials(files, "site", ROBOTS, "tcp/10.0.0.5:7447")
    for path in files.all(ROBOTS, tls=False):
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    for robot_id in ROBOTS:
        own = MissionCredentials.read(files.robot(robot_id))
        assert own.passwords == {robot_user(robot_id): hub.password(robot_user(robot_id))}
        assert own.dictionary is None and own.hub == "tcp/10.0.0.5:7447" and own.mission == "site"
        # No other role's secret anywhere in the file.
        text = files.robot(robot_id).read_text()
        assert not [secret for user, secret in hub.passwords.items() if user != robot_user(robot_id) and secret in text]
    read = MissionCredentials.read(files.folder)   # the folder is taken as it is
    assert read.passwords == hub.passwords and read.dictionary == files.users.resolve()
    assert sorted(read.robot_ids) == ROBOTS
    for role, path in ((SUBMITTER, files.submitter), (VIEWER, files.viewer)):
        config = json.loads(path.read_text())
        assert config["connect"]["endpoints"] == ["tcp/10.0.0.5:7447"]
        assert config["transport"]["auth"]["usrpwd"] == {"user": role, "password": hub.password(role)}
        zenoh.Config.from_file(str(path))


def test_existing_files_are_kept_unless_forced(tmp_path):
    files = CredentialFiles(tmp_path)
    first = write_credentials(files, "site", ROBOTS, "tcp/10.0.0.5:7447")
    with pytest.raises(CredentialsError, match="--force"):
        write_credentials(files, "site", ROBOTS, "tcp/10.0.0.5:7447")
    assert MissionCredentials.read(files.secrets).passwords == first.passwords
    second = write_credentials(files, "site", ROBOTS, "tcp/10.0.0.5:7447", force=True)
    assert second.passwords != first.passwords
    assert MissionCredentials.read(files.robot("r1")).passwords == {"robot-r1": second.password("robot-r1")}


def test_tls_credentials_carry_a_ca_and_a_hub_certificate_for_the_names(tmp_path):
    files = CredentialFiles(tmp_path)
    hub = write_credentials(files, "site", ROBOTS, "hub.example.org:7447", tls_names=["10.0.0.5"])
    assert hub.hub == "tls/hub.example.org:7447" and hub.tls
    certificate = x509.load_pem_x509_certificate(files.hub_certificate.read_bytes())
    names = certificate.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert names.get_values_for_type(x509.DNSName) == ["hub.example.org"]
    assert [str(ip) for ip in names.get_values_for_type(x509.IPAddress)] == ["10.0.0.5"]
    ca = x509.load_pem_x509_certificate(files.ca.read_bytes())
    certificate.verify_directly_issued_by(ca)
    assert MissionCredentials.read(files.robot("r0")).ca_pem == files.ca.read_text()
    config = hub_config(["tls/0.0.0.0:7447"], SessionOptions(credentials=str(files.folder)))
    assert json.loads(config.get_json("transport/link/tls/listen_certificate")) == str(files.hub_certificate.resolve())
    assert json.loads(config.get_json("access_control/enabled")) is True
    client = client_config(["tls/hub.example.org:7447"],
                           SessionOptions(credentials=str(files.robot("r0")), user=robot_user("r0")))
    assert json.loads(client.get_json("transport/auth/usrpwd/user")) == "robot-r0"
    viewer = json.loads(files.viewer.read_text())
    assert viewer["transport"]["link"]["tls"]["root_ca_certificate_base64"]


def test_a_robot_file_cannot_serve_as_the_hubs(tmp_path):
    files = CredentialFiles(tmp_path)
    write_credentials(files, "site", ROBOTS, "tcp/10.0.0.5:7447")
    with pytest.raises(CredentialsError, match="not the hub's"):
        hub_config(["tcp/127.0.0.1:0"], SessionOptions(credentials=str(files.robot("r0"))))


@pytest.mark.parametrize("hub, tls, error", [
    ("tcp/h:7447", True, "needs a tls/"), ("tls/h:7447", False, "add --tls"), ("h", False, "port"),
])
def test_a_hub_endpoint_that_does_not_fit_is_refused(hub, tls, error):
    with pytest.raises(ValueError, match=error):
        hub_endpoint(hub, tls)


def test_files_beside_a_launch_result_follow_its_name(tmp_path):
    files = CredentialFiles.beside(tmp_path / "run-seed0.json")
    assert files.secrets.name == "run-seed0.secrets.json" and files.robot("r0").name == "run-seed0.robot-r0.json"
    assert credential_files(files.secrets).robot("r3") == files.robot("r3")
    assert credential_files(tmp_path).robot("r3") == tmp_path / "robot-r3.json"


# -- the command ------------------------------------------------------------------------------
def test_the_command_writes_a_folder_the_coordinator_takes_as_it_is(tmp_path, capsys):
    out = tmp_path / "creds"
    assert cli_main(["credentials", "--hub", "tls/127.0.0.1:7447", "--out", str(out), "--mission", "site",
                     "--tls", "--names", "localhost"]) == 0
    printed = capsys.readouterr().out
    assert "--credentials" in printed and str(out) in printed
    assert cli_main(["credentials", "--hub", "tls/127.0.0.1:7447", "--out", str(out), "--mission", "site",
                     "--tls"]) == 2
    assert "--force" in capsys.readouterr().err
    assert cli_main(["coordinator", "--mission", "site", "--credentials", str(out), "--show-agents"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    robots = MissionCredentials.read(out).robot_ids
    assert len(lines) == len(robots)
    for robot_id, line in zip(robots, lines):
        assert f"--credentials {out / f'robot-{robot_id}.json'}" in line and "--connect tls/127.0.0.1:7447" in line
    assert cli_main(["coordinator", "--mission", "site", "--credentials", str(out), "--show-agents",
                     "10.1.1.1:7000"]) == 0
    assert "--connect tls/10.1.1.1:7000" in capsys.readouterr().out


def test_the_coordinator_refuses_an_open_hub_unless_told(tmp_path, capsys):
    assert cli_main(["coordinator", "--no-journal", "--quiet"]) == 2
    error = capsys.readouterr().err
    assert "refusing to start an open hub" in error and "--insecure" in error and len(error.splitlines()) == 1


def test_the_coordinator_refuses_credentials_of_another_mission_or_a_robots(tmp_path, capsys):
    out = tmp_path / "creds"
    assert cli_main(["credentials", "--hub", "tcp/127.0.0.1:7447", "--out", str(out), "--mission", "site"]) == 0
    capsys.readouterr()
    assert cli_main(["coordinator", "--mission", "other", "--credentials", str(out), "--no-journal"]) == 2
    assert "for mission site, not other" in capsys.readouterr().err
    assert cli_main(["coordinator", "--mission", "site", "--credentials", str(out / "robot-r0.json"),
                     "--no-journal"]) == 2
    assert "not the hub's" in capsys.readouterr().err


@pytest.mark.parametrize("option", ["--credentials", "--instance"])
def test_launch_no_longer_takes_options_it_would_ignore(option, capsys):
    with pytest.raises(SystemExit) as stopped:
        cli_main(["launch", option, "x"])
    assert stopped.value.code == 2 and "unrecognized arguments" in capsys.readouterr().err
