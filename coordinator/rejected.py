"""Refused submissions under a flood: every one counted, only the last `keep` kept.

A generator (or an attacker) may send a million submissions the mission
refuses; each used to become a rejected task of the mission, so memory, the
journal and the result grew with them (about 3 KB each). `RejectedLog` counts
them all and keeps the entries of the last `keep` (default
`DEFAULT_KEEP`) for the result's ``tasks`` (rejected, with their reason) and
the journal, which writes them in batches into a ring of `keep` rows
(coordinator/journal.py). The result says how many there were:
``rejected_submissions: {count, kept, limit}``.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Callable

DEFAULT_KEEP = 1000


class RejectedLog:
    """Thread-safe: submissions are refused on Zenoh's threads, read by the mission loop."""

    def __init__(self, keep: int = DEFAULT_KEEP) -> None:
        if not (isinstance(keep, int) and keep >= 0):
            raise ValueError(f"the number of refused submissions kept must be an integer >= 0, got {keep!r}")
        self.keep = keep
        self.count = 0
        self._kept: deque[tuple[int, dict]] = deque(maxlen=keep)
        self._unsaved: deque[tuple[int, dict]] = deque(maxlen=keep)   # since the last `flush`
        self._lock = threading.Lock()

    def add(self, make_entry: Callable[[int], dict]) -> None:
        """Count one more refused submission; `make_entry(n)` builds its entry (n: its number, from 0)."""
        with self._lock:
            number = self.count
            self.count += 1
            if self.keep:
                item = (number, make_entry(number))
                self._kept.append(item)
                self._unsaved.append(item)

    def restore(self, count: int, entries: list[tuple[int, dict]]) -> None:
        """Take back what a journal kept (a resumed mission)."""
        with self._lock:
            self.count = max(self.count, count)
            self._kept.extend(sorted(entries, key=lambda item: item[0]))

    def flush(self, save: Callable[[int, list[tuple[int, dict]]], None] | None) -> None:
        """Hand the entries kept since the last flush to `save(count, entries)` (the journal)."""
        with self._lock:
            unsaved, count = list(self._unsaved), self.count
            self._unsaved.clear()
        if save is not None and (unsaved or count):
            save(count, unsaved)

    @property
    def entries(self) -> list[dict]:
        with self._lock:
            return [entry for _, entry in self._kept]

    def to_json(self) -> dict:
        with self._lock:
            return {"count": self.count, "kept": len(self._kept), "limit": self.keep}
