"""docs/protocol.md: its plain-Zenoh task generator works, and it documents every key and message type."""

import json
import re
import subprocess
import sys

import pytest

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import MESSAGE_TYPES
from tsotan_dist.transport.submissions import AcceptedTask, SubmissionService
from test_protocol import EXAMPLES
from transport_support import REPO, TINY

DOC = (REPO / "docs" / "protocol.md").read_text()


def _example() -> str:
    block = DOC.split("<!-- example: task-generator -->", 1)[1]
    return re.search(r"```python\n(.*?)```", block, re.S).group(1)


@pytest.mark.zenoh
@pytest.mark.timeout(60)
def test_the_documented_task_generator_submits_against_a_real_hub(hub, keys, endpoint, tmp_path):
    graph = RobotGraph(TINY)
    service = SubmissionService(TINY, lambda c: graph.moves_between((0, 0), c) < float("inf")).serve(hub, keys)
    script = tmp_path / "generator.py"
    script.write_text(_example())
    result = subprocess.run([sys.executable, str(script), endpoint, keys.mission], capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 0, result.stderr
    replies = [json.loads(line) for line in result.stdout.splitlines()]
    assert replies[0]["status"] == "accepted" and replies[0]["cell"] == [3, 4]
    assert replies[1]["status"] == "rejected" and "outside" in replies[1]["reason"]
    assert service.accepted.get(timeout=5) == AcceptedTask(replies[0]["id"], (3, 4))
    service.close()


def test_every_key_and_message_type_is_documented():
    keys = MissionKeys("m")
    prefix = keys.prefix + "/"
    for key in (keys.tasks_submit, keys.tasks_cancel, keys.snapshot, keys.mission_events, keys.tasks_events, keys.occupied, keys.clock, keys.status, keys.control,
                keys.mission_info):
        assert f"`{key.removeprefix(prefix)}`" in DOC
    for leaf in ("hello", "cost", "plan", "state"):
        assert f"`agents/<id>/{leaf}`" in DOC
    assert "`alive/<id>`" in DOC
    for type_name in MESSAGE_TYPES:
        assert f"### `{type_name}`" in DOC


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: m.TYPE)
def test_every_wire_field_is_documented_in_its_section(message):
    section = DOC.split(f"### `{message.TYPE}`", 1)[1].split("\n### ", 1)[0]
    for field in message.to_dict():
        if field not in ("v", "type"):
            assert f"`{field}" in section or f", `{field}`" in section, field
