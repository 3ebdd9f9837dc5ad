"""A hermetic hub for the view's bus tests (the endpoint, mission and launcher fixtures are in tests/conftest.py)."""

import pytest

from tsotan_dist.keys import MissionKeys
from tsotan_dist.transport.sessions import SessionOptions, client_config, hub_config, open_session


@pytest.fixture
def keys(mission) -> MissionKeys:
    return MissionKeys(mission)


@pytest.fixture
def hub(endpoint):
    with open_session(hub_config([endpoint], SessionOptions())) as session:
        yield session


@pytest.fixture
def viewer_session(hub, endpoint):
    with open_session(client_config([endpoint], SessionOptions())) as session:
        yield session
