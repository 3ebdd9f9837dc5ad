import json
import time

import pytest
import zenoh

from tsotan_dist.transport.sessions import SessionOptions, client_config, hub_config, open_session


def _get(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


def test_hub_is_a_router_listening_without_multicast():
    config = hub_config(["tcp/0.0.0.0:7447"])
    assert _get(config, "mode") == "router"
    assert _get(config, "listen/endpoints") == ["tcp/0.0.0.0:7447"]
    assert _get(config, "scouting/multicast/enabled") is False
    assert _get(config, "transport/link/tx/lease") == 1000
    assert _get(config, "transport/link/tx/keep_alive") == 4


def test_client_connects_with_a_timeout_and_fast_retry():
    config = client_config(["tcp/10.0.0.1:7447"], SessionOptions(lease_ms=3000, connect_timeout_ms=250))
    assert _get(config, "mode") == "client"
    assert _get(config, "connect/endpoints") == ["tcp/10.0.0.1:7447"]
    assert _get(config, "connect/timeout_ms") == 250
    assert _get(config, "connect/retry")["period_init_ms"] == 100
    assert _get(config, "transport/link/tx/lease") == 3000
    assert _get(config, "scouting/multicast/enabled") is False


def test_shared_memory_is_off_unless_asked_for():
    assert _get(hub_config(["tcp/127.0.0.1:1"]), "transport/shared_memory/enabled") is False
    assert _get(client_config(["tcp/127.0.0.1:1"]), "transport/shared_memory/enabled") is False
    asked = client_config(["tcp/127.0.0.1:1"], SessionOptions(shared_memory=True))
    assert _get(asked, "transport/shared_memory/enabled") is True


def test_a_config_file_decides_all_but_mode_and_endpoints(tmp_path):
    path = tmp_path / "z.json5"
    path.write_text('{ mode: "peer", transport: { link: { tx: { lease: 2500 } } } }')
    config = client_config(["tcp/127.0.0.1:1"], SessionOptions(config_file=str(path)))
    assert _get(config, "mode") == "client"
    assert _get(config, "transport/link/tx/lease") == 2500
    assert _get(config, "connect/endpoints") == ["tcp/127.0.0.1:1"]


@pytest.mark.parametrize("options", [dict(lease_ms=10), dict(keep_alive=0), dict(connect_timeout_ms=-5),
                                     dict(retry_initial_ms=900, retry_max_ms=100), dict(config_file="/nonexistent")])
def test_bad_options_are_refused(options):
    with pytest.raises(ValueError):
        SessionOptions(**options)


def test_bad_endpoints_are_refused():
    with pytest.raises(ValueError):
        hub_config(["7447"])


@pytest.mark.zenoh
def test_client_and_hub_talk_over_a_unix_socket(hub, client, keys):
    received = []
    hub.declare_subscriber(keys.clock, received.append)
    client.put(keys.clock, b"x")
    for _ in range(100):
        if received:
            break
        time.sleep(0.01)
    assert received and received[0].payload.to_bytes() == b"x"


@pytest.mark.zenoh
def test_a_client_without_a_hub_fails_to_open_after_its_timeout(endpoint):
    with pytest.raises(zenoh.ZError):
        with open_session(client_config([endpoint], SessionOptions(connect_timeout_ms=200))):
            pass


_LEFT_OPEN = """
import sys, zenoh
from tsotan_dist.transport.sessions import hub_config, open_guarded
session = {opener}(hub_config([sys.argv[1]]))
session.declare_subscriber("tsotan/x/**", lambda sample: None)   # a Python callback: a non-daemon thread
{ending}
"""


def _run_left_open(endpoint, opener, ending, timeout):
    import subprocess
    import sys
    from transport_support import REPO, python_env
    process = subprocess.Popen([sys.executable, "-c", _LEFT_OPEN.format(opener=opener, ending=ending), endpoint],
                               cwd=REPO, env=python_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        return None
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.zenoh
@pytest.mark.timeout(60)
@pytest.mark.parametrize("ending, code", [("sys.exit(3)", 3), ("raise KeyboardInterrupt", -2),
                                          ("raise RuntimeError('boom')", 1)])
def test_a_guarded_session_left_open_does_not_hang_the_interpreter_at_exit(endpoint, ending, code):
    assert _run_left_open(endpoint, "open_guarded", ending, timeout=20) == code


@pytest.mark.zenoh
@pytest.mark.timeout(60)
def test_an_unguarded_session_left_open_does_hang_which_is_why_the_guard_exists(endpoint):
    assert _run_left_open(endpoint.replace("z.sock", "y.sock"), "zenoh.open", "sys.exit(3)", timeout=3) is None
