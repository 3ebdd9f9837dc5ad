"""The published schema of tsotan.result/1 (docs/schema/result-1.schema.json) and its description
(docs/result.md): real results match it, broken ones do not, and the doc names every field."""

import copy
import re

import pytest

from tsotan_dist.config import spec_from_dict
from tsotan_dist.runner import mission_result
from tsotan_dist.simulator import simulate

from launching import REPO
from result_schema import _VALIDATOR, validate_result

SMALL = {"map": {"generator": "random", "width": 12, "height": 12, "seed": 2},
         "robots": {"count": 2}, "tasks": {"initial": 3, "queued": 2, "probability": 0.5}}


@pytest.fixture(scope="module")
def finished():
    return mission_result(simulate(spec_from_dict(SMALL), seed=1))


def test_finished_and_stopped_missions_match_the_schema(finished):
    validate_result(finished)
    stopped = mission_result(simulate(spec_from_dict({**SMALL, "mission": {"max_timesteps": 2}}), seed=1))
    validate_result(stopped)
    assert stopped["makespan"] is None


@pytest.mark.parametrize("label, breaks", [
    ("a makespan for an unfinished mission", lambda r: r.update(completed=False, stopped_reason="x")),
    ("no makespan for a finished one", lambda r: r.update(makespan=None)),
    ("an unknown task status", lambda r: r["tasks"][0].update(status="lost")),
    ("a refused task without its reason", lambda r: r["tasks"][0].update(status="rejected")),
    ("a completed task without its robot", lambda r: r["tasks"][0].pop("completed_by")),
    ("a cell with three coordinates", lambda r: r["robots"][0]["path"].append([1, 2, 3])),
    ("a missing field", lambda r: r.pop("clock")),
    ("another schema", lambda r: r.update(schema="tsotan.result/2")),
])
def test_broken_results_are_caught(finished, label, breaks):
    broken = copy.deepcopy(finished)
    breaks(broken)
    assert list(_VALIDATOR.iter_errors(broken)), label


def test_the_doc_names_every_field_of_the_schema():
    doc = (REPO / "docs" / "result.md").read_text(encoding="utf-8")
    schema = _VALIDATOR.schema
    named = set(re.findall(r"`([a-z_]+)`", doc))
    fields = set(schema["properties"])
    for key in ("map", "robots", "tasks", "bounds", "gathers", "clock", "reassignments", "recovery", "faults"):
        node = schema["properties"][key]
        fields |= set(node.get("properties") or node.get("items", {}).get("properties", {}))
    fields |= set(schema["properties"]["clock"]["properties"]["background"]["properties"])
    assert fields - named == set(), f"fields of the schema docs/result.md does not describe: {sorted(fields - named)}"
