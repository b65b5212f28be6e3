"""The agent's event log: one JSON object per line, flushed per line, for ``sim`` and operators.

Each event carries ``t_s`` on the mission clock, ``kind`` and ``observer`` (the UAV whose agent
saw it); the kinds and their fields are listed in ``sim``'s report contract.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import IO, Any

from agent.runtime.clock import MissionClock

__all__ = ["EventLog"]

_log = logging.getLogger("agent.runtime.events")


class EventLog:
    """Appends events to a file (or nowhere) and mirrors them to the log at DEBUG."""

    def __init__(self, path: str | Path | None, observer: str, clock: MissionClock) -> None:
        self._observer = observer
        self._clock = clock
        self._file: IO[str] | None = (
            open(path, "a", encoding="utf-8", buffering=1) if path is not None else None  # noqa: SIM115
        )

    def emit(self, kind: str, **fields: Any) -> dict[str, Any]:
        """Record one event; returns it (tests read it back)."""
        event: dict[str, Any] = {
            "t_s": round(self._clock.now_s(), 4),
            "kind": kind,
            "observer": self._observer,
        }
        event.update(fields)
        _log.debug("event %s", event)
        if self._file is not None:
            self._file.write(json.dumps(event, separators=(",", ":")) + "\n")
        return event

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
