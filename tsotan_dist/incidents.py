"""Failures a decision survived: what broke, where, and what the mission did instead.

No exception in planning, assignment or cost handling ends a mission. The
policy catches it at the decision's phase (``assignment``: gathering costs,
Ω, the solve; ``planning``: the window's paths), falls back (the routes in
force are kept; robots without a window's paths stand still, which never
collides) and records an incident here. The result lists them
(``incidents``); the first incident of each phase and kind is logged as one
error line, later ones of the same kind only at debug level, so a failure that
repeats every window does not flood the log.
"""

from __future__ import annotations

import logging
import traceback
from dataclasses import dataclass, field

log = logging.getLogger("tsotan.incidents")

MAX_KEPT = 1000      # incidents listed in a result; `count` goes on counting past them


@dataclass
class IncidentLog:
    """The incidents of one mission, in the order they happened."""

    entries: list[dict] = field(default_factory=list)
    count: int = 0

    def record(self, t: int, phase: str, error: BaseException, fallback: str, **detail) -> dict:
        kind = type(error).__name__
        entry = {"t": t, "phase": phase, "error": f"{kind}: {error}"[:500], "fallback": fallback, **detail}
        first = all((e["phase"], e["error"].split(":")[0]) != (phase, kind) for e in self.entries)
        self.count += 1
        if len(self.entries) < MAX_KEPT:
            self.entries.append(entry)
        if first:
            log.error("t=%d: %s failed (%s: %s); %s", t, phase, kind, error, fallback)
        else:
            log.debug("t=%d: %s failed again (%s: %s); %s", t, phase, kind, error, fallback)
        log.debug("%s", "".join(traceback.format_exception(error)))
        return entry

    def copy(self) -> IncidentLog:
        return IncidentLog([dict(e) for e in self.entries], self.count)

    def to_json(self) -> dict:
        return {"count": self.count, "list": [dict(e) for e in self.entries]}

    @classmethod
    def from_json(cls, data: dict | None) -> IncidentLog:
        if not data:
            return cls()
        return cls([dict(e) for e in data.get("list", [])], int(data.get("count", 0)))
