"""The coordinator's "submit tasks with" line is a command that reaches its hub as written."""

from coordinator.service import CoordinatorOptions, submit_hint
from tsotan_dist.transport import SessionOptions


def test_an_open_hub_is_reached_on_its_local_endpoint():
    options = CoordinatorOptions(listen=("tcp/0.0.0.0:7555",))
    assert submit_hint("m", options) == "tsotan submit --mission m --connect tcp/127.0.0.1:7555 X Y"


def test_a_secure_hub_needs_the_submitter_config_written_beside_its_secrets(tmp_path):
    secrets = tmp_path / "run.secrets.json"
    secrets.write_text("{}")
    options = CoordinatorOptions(session=SessionOptions(credentials=str(secrets)))
    assert submit_hint("m", options) == "tsotan submit --mission m --config SUBMITTER.json5 X Y"
    (tmp_path / "run.submitter.json5").write_text("{}")
    assert submit_hint("m", options) == f"tsotan submit --mission m --config {tmp_path / 'run.submitter.json5'} X Y"
