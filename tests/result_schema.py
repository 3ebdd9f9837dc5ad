"""Every mission result the tests make is checked against the published JSON Schema of ``tsotan.result/1``
(docs/schema/result-1.schema.json, described field by field in docs/result.md).

Two ways in, both installed by tests/conftest.py: results built in the test process go through
`tsotan_dist.runner.mission_result`, which is wrapped here before any test module imports it; results written
by other processes (`tsotan launch`, `coordinator`, `simulate --out`) are found in the test's tmp_path when
it ends.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import jsonschema

from launching import REPO

SCHEMA_FILE = REPO / "docs" / "schema" / "result-1.schema.json"
_VALIDATOR = jsonschema.Draft202012Validator(json.loads(SCHEMA_FILE.read_text(encoding="utf-8")))


def validate_result(result: dict, where: str = "result") -> None:
    """AssertionError naming the first fields of `result` that break the schema."""
    errors = sorted(_VALIDATOR.iter_errors(result), key=lambda error: list(error.absolute_path))
    assert not errors, f"{where} breaks tsotan.result/1: " + "; ".join(
        f"{'/'.join(map(str, error.absolute_path)) or '(top)'}: {error.message[:200]}" for error in errors[:5])


def install_result_validation() -> None:
    """Wrap `mission_result` so that every result built in this process is validated as it is made."""
    from tsotan_dist import runner

    if getattr(runner.mission_result, "validated", False):
        return
    made = runner.mission_result

    @functools.wraps(made)
    def mission_result(outcome):
        result = made(outcome)
        validate_result(result, "mission_result")
        return result

    mission_result.validated = True
    runner.mission_result = mission_result


def validate_written_results(folder: Path) -> int:
    """Validate every result file under `folder`; returns how many there were."""
    checked = 0
    for path in folder.rglob("*.json"):
        try:
            document = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue                 # not JSON (or a test's deliberately broken file): not a result
        if isinstance(document, dict) and document.get("schema") == "tsotan.result/1":
            validate_result(document, str(path))
            checked += 1
    return checked
