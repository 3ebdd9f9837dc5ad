"""The small mission the launch tests run (the hub, mission and launcher fixtures are in tests/conftest.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from launching import mission_toml


@pytest.fixture
def small_config(tmp_path):
    def write(tick_s: float = 0.0) -> Path:
        path = tmp_path / f"small-{tick_s}.toml"
        path.write_text(mission_toml(robots=3, initial=3, queued=3, probability=0.3, tick_s=tick_s))
        return path
    return write
