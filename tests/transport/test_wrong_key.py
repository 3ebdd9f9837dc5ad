"""Whatever a handler is given is the message published on that key, even while sessions reconnect.

Eclipse Zenoh 1.10 hands a client's subscriber messages published on other
keys right after the client reconnects to its router (`transport.delivery`
says why). This test makes it happen: one hub publishing a mission's plans,
ticks, occupied cells and task events, six client processes subscribed through
`AioBridge`, and processes stopped (SIGSTOP) past their lease and resumed, again
and again, so that links expire and sessions re-declare everything. Every
payload a handler was given is then compared with what the hub sent on that key.

Before the fix (no key tags, 63a73cc) it failed in 1 of 3 runs (9 payloads of
other keys at one reconnect), and in 2 of 6 runs counting an earlier version in
which every receiver took every plan (stopping only the hub, or only the
receivers, reproduced nothing in 6 runs). It is probabilistic before the fix;
after it the verdict does not depend on timing: a message with another key's
tag never reaches a handler.
"""

from __future__ import annotations

import json
import random
import signal
import socket
import sys
import time
import uuid

from transport_support import REPO

ROBOTS = 40
RECEIVERS = 6
STRESS_S = 12.0      # about five SIGSTOPs past the lease, each a re-declaration of every subscriber
SUPPORT = str(REPO / "tests" / "transport" / "key_stress.py")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_no_payload_reaches_a_handler_on_another_key(processes, tmp_path):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    mission = f"test-{uuid.uuid4().hex[:12]}"
    common = [endpoint, mission, str(ROBOTS)]
    hub_out = tmp_path / "hub.json"
    hub = processes.start([sys.executable, SUPPORT, "hub", *common, str(STRESS_S), str(hub_out)])
    assert hub.stdout.readline().strip() == "ready"
    outs = [tmp_path / f"receiver-{i}.json" for i in range(RECEIVERS)]
    receivers = [processes.start([sys.executable, SUPPORT, "receive", *common, str(STRESS_S + 4), str(out), str(i)])
                 for i, out in enumerate(outs)]
    for receiver in receivers:
        assert receiver.stdout.readline().strip() == "ready"
    chance = random.Random(21)
    stops = 0
    end = time.monotonic() + STRESS_S - 3
    while time.monotonic() < end:
        victim = chance.choice([*receivers, hub])
        victim.send_signal(signal.SIGSTOP)
        time.sleep(chance.uniform(0.8, 2.0))   # past the 1 s lease: the link expires and is re-opened
        victim.send_signal(signal.SIGCONT)
        stops += 1
        time.sleep(chance.uniform(0.1, 0.8))
    for process in [hub, *receivers]:
        process.communicate(timeout=60)
        assert process.returncode == 0
    sent = set(json.loads(hub_out.read_text())["sent"])
    delivered = wrong = dropped = 0
    examples = []
    for out in outs:
        report = json.loads(out.read_text())
        dropped += report["dropped"]
        for key, payload_digest in report["got"]:
            delivered += 1
            if payload_digest not in sent:
                wrong += 1
                examples.append(key)
    assert stops >= 3 and delivered > 5_000
    assert wrong == 0, (f"{wrong} of {delivered} delivered payloads were not sent on their key (e.g. on "
                        f"{examples[:3]}); {dropped} were dropped for another key's tag")
