"""The Zenoh transport: sessions, the asyncio bridge, presence, cost gathering, submissions, the coordinator's bus.

Importing this package loads Zenoh; the transport-free parts of the project never do. Names are
loaded on first use, so a submitter that only needs sessions does not load the cost machinery (scipy).
"""

import importlib

_HOMES = {
    "AioBridge": "aio",
    "GatherBudget": "gather", "GatherReport": "gather", "ZenohCostSource": "gather",
    "Presence": "liveliness", "declare_presence": "liveliness",
    "CoordinatorBus": "mission_bus",
    "DEFAULT_ENDPOINT": "sessions", "SessionOptions": "sessions", "client_config": "sessions",
    "close_session": "sessions", "hub_config": "sessions", "open_guarded": "sessions", "open_session": "sessions",
    "AcceptedTask": "submissions", "Reachability": "submissions", "SubmissionService": "submissions",
    "CancelService": "cancels", "SnapshotService": "snapshots",
}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
