"""The docs stay true to the code: every module docs/architecture.md names exists, and no doc cites a file
the repository does not have (the old "CONTRACT")."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("tsotan_dist", "tsotan_view", "agents", "coordinator")


def _module_exists(name: str) -> bool:
    candidates = [REPO / name] + [REPO / package / name for package in PACKAGES] + \
                 [REPO / "tsotan_dist" / sub / name for sub in ("assignment", "paths", "transport", "commands")]
    return any(path.exists() for path in candidates)


def test_every_module_the_architecture_names_exists():
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    named = set(re.findall(r"`([\w/]+\.py)`", text)) | set(re.findall(r"\(([\w/]+\.py)[,)]", text))
    assert len(named) > 20
    missing = sorted(name for name in named if not _module_exists(name))
    assert missing == [], f"docs/architecture.md names modules that do not exist: {missing}"


def test_no_doc_cites_the_missing_contract_file():
    citing = sorted(str(path.relative_to(REPO)) for path in [REPO / "README.md", *(REPO / "docs").rglob("*.md")]
                    if "CONTRACT" in path.read_text(encoding="utf-8"))
    assert citing == []
