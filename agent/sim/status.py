"""Live status of ``swarmplan sim``: tail the agents' events and the vehicles' tracks.

One line per UAV: state, channel, progress along its current plan, distance to the nearest
peer, epoch. On a terminal the block is redrawn in place; otherwise (a log, a pipe) it is printed
as plain lines every few seconds. The files are read incrementally and a line still being
written is left for the next poll.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, TextIO

import numpy as np

from agent.sim.report import TRACK_GAP_S, kept_up, parse_event
from agent.sim.track import TrackRow

__all__ = [
    "EventTail",
    "StatusBoard",
    "StatusRenderer",
    "TailReader",
    "TrackTail",
    "progress_along",
]


class TailReader:
    """Complete new lines of a growing file since the last call."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh: BinaryIO | None = None
        self._partial = b""

    def read_lines(self) -> list[str]:
        """The lines completed since the last call (none while the file does not exist)."""
        if self._fh is None:
            try:
                self._fh = self.path.open("rb")
            except OSError:
                return []
        chunk = self._fh.read()
        if not chunk:
            return []
        data = self._partial + chunk
        *lines, self._partial = data.split(b"\n")
        return [ln.decode("utf-8", errors="replace") for ln in lines if ln.strip()]

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class EventTail:
    """New events (JSON objects with a ``t_s``) of one agent's events file."""

    def __init__(self, path: Path) -> None:
        self._reader = TailReader(path)

    def close(self) -> None:
        self._reader.close()

    def poll(self) -> list[dict[str, Any]]:
        return [ev for ev in map(parse_event, self._reader.read_lines()) if ev is not None]


class TrackTail:
    """The latest sample of one vehicle's track CSV."""

    def __init__(self, path: Path, uav: str) -> None:
        self._reader = TailReader(path)
        self._uav = uav
        self._cols: dict[str, int] | None = None
        self.latest: TrackRow | None = None
        self.lost_s = 0.0
        """Simulated time missing between samples (a vehicle that fell behind skips) [s]."""

    def close(self) -> None:
        self._reader.close()

    def poll(self) -> TrackRow | None:
        """Read what is new; return the latest sample seen so far."""
        for line in self._reader.read_lines():
            cells = [c.strip() for c in line.split(",")]
            if self._cols is None:
                self._cols = {name: i for i, name in enumerate(cells)}
                continue
            try:
                c = self._cols
                row = TrackRow(
                    float(cells[c["t_s"]]),
                    cells[c["uav"]] if "uav" in c else self._uav,
                    cells[c["lat"]],
                    cells[c["lon"]],
                    cells[c["alt_m"]],
                )
                float(row.lat), float(row.lon), float(row.alt_m)
            except (KeyError, IndexError, ValueError):
                continue
            if self.latest is None or row.t_s >= self.latest.t_s:
                if self.latest is not None and row.t_s - self.latest.t_s > TRACK_GAP_S:
                    self.lost_s += row.t_s - self.latest.t_s
                self.latest = row
        return self.latest


def progress_along(waypoints: Sequence[Sequence[float]], position: Sequence[float]) -> float:
    """Fraction [0, 1] of the polyline's length before the point nearest ``position`` (2-D)."""
    w = np.asarray(waypoints, dtype=float)[:, :2]
    p = np.asarray(position, dtype=float)[:2]
    if len(w) < 2:
        return 1.0
    a, b = w[:-1], w[1:]
    ab = b - a
    seg = np.linalg.norm(ab, axis=1)
    total = float(seg.sum())
    if total <= 0:
        return 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(seg > 0, np.einsum("ij,ij->i", p - a, ab) / seg**2, 0.0)
    u = np.clip(u, 0.0, 1.0)
    d = np.linalg.norm(a + u[:, None] * ab - p, axis=1)
    k = int(np.argmin(d))
    return float((seg[:k].sum() + u[k] * seg[k]) / total)


@dataclass
class _UavStatus:
    state: str = "starting"
    channel: str | None = None
    epoch: int | None = None
    waypoints: list[list[float]] | None = None
    position: tuple[float, float, float] | None = None
    fate: str | None = None
    """Set by the orchestrator: killed, lost, frozen (overrides the agent's own state)."""


_STATE_OF_KIND = {
    "go": "go",
    "airborne": "airborne",
    "deviation": "deviated",
    "plan": "planned",
    "mission_accepted": "flying",
    "mission_rejected": "rejected",
    "target_reached": "reached",
}


@dataclass
class StatusBoard:
    """What the status lines show, kept up to date from events and ground truth."""

    uavs: dict[str, _UavStatus] = field(default_factory=dict)
    loop_lag_s: float = 0.0
    """The worst event-loop lag an agent reported (not a frozen one's) [s, wall]."""
    vehicle_lost_s: float = 0.0
    """The most simulated time a vehicle lost (gaps in its track) [s]."""
    frozen: set[str] = field(default_factory=set)
    """UAVs whose agent sim froze at some time: their loop stood still on purpose, and the
    thawed agent reports the pause."""

    def keeps_up(self) -> bool:
        """Whether the machine keeps up with the speedup (``agent.sim.report``'s limits)."""
        return kept_up(self.loop_lag_s, self.vehicle_lost_s)

    def lag_text(self) -> str:
        """What the header says about the lag ("" while there is none)."""
        if self.loop_lag_s <= 0.0 and self.vehicle_lost_s <= 0.0:
            return ""
        return (f"  LAG: agent loop {self.loop_lag_s:.2f} s late, vehicles lost "
                f"{self.vehicle_lost_s:.1f} s")

    def add(self, uav: str) -> None:
        self.uavs.setdefault(uav, _UavStatus())

    def set_fate(self, uav: str, fate: str | None) -> None:
        self.add(uav)
        self.uavs[uav].fate = fate
        if fate == "frozen":
            self.frozen.add(uav)

    def set_position(self, uav: str, enu: tuple[float, float, float] | None) -> None:
        self.add(uav)
        self.uavs[uav].position = enu

    def on_event(self, ev: Mapping[str, Any]) -> None:
        """Fold one agent event into its observer's line."""
        who = ev.get("observer")
        if not isinstance(who, str) or who not in self.uavs:
            return
        st = self.uavs[who]
        kind = ev.get("kind")
        if kind == "loop_lag" and who not in self.frozen and isinstance(ev.get("lag_s"),
                                                                      int | float):
            self.loop_lag_s = max(self.loop_lag_s, float(ev["lag_s"]))
        if isinstance(ev.get("epoch"), int) and kind in ("epoch", "allocation"):
            st.epoch = max(st.epoch or 0, int(ev["epoch"]))
        if kind == "allocation" and isinstance(ev.get("channel"), str):
            st.channel = ev["channel"]
        if kind in ("plan", "mission_accepted", "target_reached") and ev.get("uav", who) != who:
            return
        if kind == "plan":
            if isinstance(ev.get("channel"), str):
                st.channel = ev["channel"]
            wps = ev.get("waypoints_enu")
            if isinstance(wps, list) and len(wps) >= 2:
                st.waypoints = wps
        if kind == "vehicle_link":
            st.state = "flying" if ev.get("up") and st.state == "link-down" else st.state
            if not ev.get("up"):
                st.state = "link-down"
        elif isinstance(kind, str) and kind in _STATE_OF_KIND:
            st.state = _STATE_OF_KIND[kind]

    def lines(self) -> list[str]:
        """One line per UAV, in id order."""
        out = []
        for uav in sorted(self.uavs, key=_natural):
            st = self.uavs[uav]
            progress = "  - "
            if st.waypoints is not None and st.position is not None:
                progress = f"{progress_along(st.waypoints, st.position):4.0%}"
            near, peer = self._nearest(uav)
            near_txt = f"{near:7.1f} m {peer:<6}" if peer else "      -        "
            out.append(
                f"{uav:<8} {st.fate or st.state:<9} {st.channel or '-':<8} {progress} "
                f"nearest {near_txt} epoch {st.epoch if st.epoch is not None else '-'}"
            )
        return out

    def _nearest(self, uav: str) -> tuple[float, str]:
        me = self.uavs[uav].position
        best, who = math.inf, ""
        if me is None:
            return best, who
        for other, st in self.uavs.items():
            if other == uav or st.position is None or st.fate == "lost":
                continue
            d = math.dist(me, st.position)
            if d < best:
                best, who = d, other
        return best, who


def _natural(uav: str) -> tuple[Any, ...]:
    import re

    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", uav))


class StatusRenderer:
    """Draw the board: in place on a terminal, plain blocks every ``plain_interval_s`` otherwise."""

    def __init__(
        self, stream: TextIO, tty: bool, plain_interval_s: float = 5.0, tty_interval_s: float = 0.25
    ) -> None:
        self.stream = stream
        self.tty = tty
        self.plain_interval_s = plain_interval_s
        self.tty_interval_s = tty_interval_s
        self._drawn = 0
        self._last_plain = -math.inf
        self._last_tty = -math.inf

    def due(self, wall_s: float) -> bool:
        """Whether a drawing now would show (callers skip building the lines otherwise)."""
        if self.tty:
            return wall_s - self._last_tty >= self.tty_interval_s
        return wall_s - self._last_plain >= self.plain_interval_s

    def draw(self, header: str, lines: Sequence[str], wall_s: float) -> None:
        if self.tty:
            self._last_tty = wall_s
            if self._drawn:
                self.stream.write(f"\x1b[{self._drawn}F")
            for text in (header, *lines):
                self.stream.write("\x1b[2K" + text + "\n")
            # a UAV that left the board leaves stale lines below: clear them
            extra = self._drawn - (len(lines) + 1)
            for _ in range(max(0, extra)):
                self.stream.write("\x1b[2K\n")
            if extra > 0:
                self.stream.write(f"\x1b[{extra}F")
            self._drawn = len(lines) + 1
        elif wall_s - self._last_plain >= self.plain_interval_s:
            self._last_plain = wall_s
            self.stream.write("\n".join((header, *lines)) + "\n")
        self.stream.flush()

    def done(self) -> None:
        """Leave the last drawing on screen and move on."""
        self._drawn = 0
