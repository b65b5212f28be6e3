"""The ground truth of a ``swarmplan sim`` run: the vehicles' tracks, separation, threats.

The ground truth is what the vehicle simulators wrote (``t_s,uav,lat,lon,alt_m``, one shared
clock), never what the agents claim. Separation is computed between the piecewise-linear
interpolations of two tracks over the time both exist, exactly: on every interval between the
union of their sample times the relative position is linear, so its closest approach has a closed
form. A UAV "enters a threat" when any sample lies horizontally inside a threat circle (threats
are vertical cylinders, as in planning).

Separation is reported twice: the minimum over the whole run, and the closest approach in
flight. A UAV is in flight from when it is first more than :data:`EN_ROUTE_M` horizontally from
where its track begins until it is last that far from where its track ends; a pair is in flight
while at least one of the two is. Its closest approach in flight is the smallest local minimum
of their distance inside that time (:func:`pair_closest_approach`): the fleet's formation on the
ground, over the starts and at the target slots is left out, and so is the moment it breaks up,
and what remains is where two UAVs came towards each other and passed.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pymap3d
from numpy.typing import NDArray

from planners.scene import Point2

__all__ = [
    "EN_ROUTE_M",
    "TRACK_HEADER",
    "Pair",
    "Separation",
    "ThreatCircle",
    "ThreatHit",
    "TrackRow",
    "UavTrack",
    "in_flight",
    "merge_tracks",
    "pair_closest_approach",
    "pair_min_distance",
    "read_track_rows",
    "separation",
    "threat_hits",
    "tracks_enu",
    "write_track_csv",
]

TRACK_HEADER = ("t_s", "uav", "lat", "lon", "alt_m")

EN_ROUTE_M = 5.0
"""A UAV is in flight while it is farther than this horizontally from both ends of its track [m]
(the target tolerance of :mod:`agent.sim.report`)."""


@dataclass(frozen=True, order=True)
class TrackRow:
    """One ground-truth sample; lat/lon/alt kept as written, so merging loses no precision."""

    t_s: float
    uav: str
    lat: str
    lon: str
    alt_m: str


@dataclass(frozen=True, eq=False)
class UavTrack:
    """One UAV's ground truth in local ENU metres, sorted by time, one sample per instant."""

    uav: str
    t_s: NDArray[np.float64] = field(repr=False)
    """(n,) sample times on the sim clock [s], strictly increasing."""
    enu: NDArray[np.float64] = field(repr=False)
    """(n, 3) positions (east, north, up) relative to the mission origin [m]."""


@dataclass(frozen=True)
class ThreatCircle:
    """A threat as the checks need it."""

    name: str
    center: Point2
    radius_m: float


@dataclass(frozen=True)
class Pair:
    """The closest approach between two UAVs."""

    distance_m: float
    t_s: float
    uavs: tuple[str, str]


@dataclass(frozen=True)
class Separation:
    """Minimum flown 3-D separation overall and per UAV."""

    closest: Pair | None
    """None when no two tracks overlap in time."""
    per_uav_m: Mapping[str, float]
    """Each UAV's smallest distance to any other UAV [m]; inf when it never met one."""


@dataclass(frozen=True)
class ThreatHit:
    """Samples of one UAV inside threat circles."""

    samples: int
    first_t_s: float
    threat: str
    """The threat of the first offending sample."""


def read_track_rows(path: str | Path, default_uav: str) -> list[TrackRow]:
    """Read a vehicle's track CSV; a torn last line (still being written) is skipped.

    The header names the columns; ``uav`` may be missing (then ``default_uav``), other columns
    are ignored.
    """
    rows: list[TrackRow] = []
    p = Path(path)
    if not p.exists():
        return rows
    with p.open(newline="") as fh:
        reader = csv.DictReader(fh)
        for rec in reader:
            try:
                t_s = float(rec["t_s"])
                lat, lon, alt = rec["lat"], rec["lon"], rec["alt_m"]
                float(lat), float(lon), float(alt)
            except (KeyError, TypeError, ValueError):
                continue
            if not math.isfinite(t_s):
                continue
            rows.append(TrackRow(t_s, rec.get("uav") or default_uav, lat, lon, alt))
    return rows


def merge_tracks(tracks: Iterable[Sequence[TrackRow]]) -> list[TrackRow]:
    """All vehicles' rows in one list sorted by time (then UAV id), as ``--track`` wants."""
    merged = [row for rows in tracks for row in rows]
    merged.sort(key=lambda r: (r.t_s, r.uav))
    return merged


def write_track_csv(path: str | Path, rows: Iterable[TrackRow]) -> None:
    """Write the merged ground truth with the contract's header ``t_s,uav,lat,lon,alt_m``."""
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRACK_HEADER)
        for r in rows:
            w.writerow((f"{r.t_s:.3f}", r.uav, r.lat, r.lon, r.alt_m))


def tracks_enu(rows: Iterable[TrackRow], origin: tuple[float, float, float]) -> dict[str, UavTrack]:
    """Group rows by UAV and convert to ENU around ``origin`` (lat [deg], lon [deg], alt [m])."""
    by_uav: dict[str, list[TrackRow]] = {}
    for r in rows:
        by_uav.setdefault(r.uav, []).append(r)
    out: dict[str, UavTrack] = {}
    for uav, rs in by_uav.items():
        t = np.array([r.t_s for r in rs])
        geo = np.array([[float(r.lat), float(r.lon), float(r.alt_m)] for r in rs])
        e, n, u = pymap3d.geodetic2enu(geo[:, 0], geo[:, 1], geo[:, 2], *origin)
        enu = np.column_stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)])
        out[uav] = _make_track(uav, t, enu)
    return out


def _make_track(uav: str, t_s: NDArray[np.float64], enu: NDArray[np.float64]) -> UavTrack:
    """Sort by time and keep the last sample of any repeated instant."""
    order = np.argsort(t_s, kind="stable")
    t, p = t_s[order], enu[order]
    keep = np.append(np.diff(t) > 0, True)
    return UavTrack(uav, t[keep], p[keep])


# --------------------------------------------------------------------------- ground truth


def in_flight(track: UavTrack) -> tuple[float, float] | None:
    """When ``track`` is in flight (see the module docstring): (from, to) [s], or None when it
    never left the ends of its track."""
    if not len(track.t_s):
        return None
    xy = track.enu[:, :2]
    away = (np.linalg.norm(xy - xy[0], axis=1) > EN_ROUTE_M) & (
        np.linalg.norm(xy - xy[-1], axis=1) > EN_ROUTE_M)
    if not away.any():
        return None
    k = np.flatnonzero(away)
    # from the last sample at the start to the first one at the end: the interpolated track
    # leaves and reaches the EN_ROUTE_M circles between those samples
    first, last = max(int(k[0]) - 1, 0), min(int(k[-1]) + 1, len(track.t_s) - 1)
    return float(track.t_s[first]), float(track.t_s[last])


def _relative(a: UavTrack, b: UavTrack, t_from_s: float, t_to_s: float
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Times (every sample of either track while both exist, within the bounds) and the
    relative position ``a - b`` at each [s, m]; None when they do not overlap in that time."""
    lo = max(a.t_s[0], b.t_s[0], t_from_s)
    hi = min(a.t_s[-1], b.t_s[-1], t_to_s)
    if lo > hi:
        return None
    ts = np.union1d(a.t_s, b.t_s)
    ts = np.unique(np.concatenate(([lo, hi], ts[(ts >= lo) & (ts <= hi)])))
    return ts, _interp(a, ts) - _interp(b, ts)


def pair_min_distance(a: UavTrack, b: UavTrack, t_from_s: float = -math.inf,
                      t_to_s: float = math.inf) -> tuple[float, float] | None:
    """Exact minimum 3-D distance between two linearly interpolated tracks while both exist
    (and within ``t_from_s`` .. ``t_to_s``).

    Returns:
        (distance [m], time [s]) or None when the tracks do not overlap in that time.
    """
    got = _relative(a, b, t_from_s, t_to_s)
    if got is None:
        return None
    ts, rel = got
    if len(ts) == 1:
        return float(np.linalg.norm(rel[0])), float(ts[0])
    r0, dv = rel[:-1], np.diff(rel, axis=0)
    vv = np.einsum("ij,ij->i", dv, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(vv > 0, -np.einsum("ij,ij->i", r0, dv) / vv, 0.0)
    tau = np.clip(tau, 0.0, 1.0)
    d = np.linalg.norm(r0 + tau[:, None] * dv, axis=1)
    k = int(np.argmin(d))
    return float(d[k]), float(ts[k] + tau[k] * (ts[k + 1] - ts[k]))


def pair_closest_approach(a: UavTrack, b: UavTrack, t_from_s: float = -math.inf,
                          t_to_s: float = math.inf) -> tuple[float, float] | None:
    """The closest approach of two tracks strictly inside ``t_from_s`` .. ``t_to_s``: the
    smallest local minimum of their distance, where it stops shrinking and grows again.

    A minimum at either bound is no approach (two UAVs drawing apart from their formation, or
    closing in on their target slots); so is a distance that stays constant.

    Returns:
        (distance [m], time [s]) or None when the distance has no such minimum.
    """
    got = _relative(a, b, t_from_s, t_to_s)
    if got is None or len(got[0]) < 2:
        return None
    ts, rel = got
    r0, dv = rel[:-1], np.diff(rel, axis=0)
    vv = np.einsum("ij,ij->i", dv, dv)
    slope0 = np.einsum("ij,ij->i", r0, dv)  # d(|rel|^2)/2 at each segment's start, per unit
    slope1 = np.einsum("ij,ij->i", rel[1:], dv)  # ... and at its end
    found: list[tuple[float, float]] = []
    inside = (slope0 < 0) & (slope1 > 0) & (vv > 0)  # a minimum within a segment
    for k in np.flatnonzero(inside):
        tau = -slope0[k] / vv[k]
        found.append((float(np.linalg.norm(r0[k] + tau * dv[k])),
                      float(ts[k] + tau * (ts[k + 1] - ts[k]))))
    # a minimum at a sample between two segments: not growing into it, not shrinking out of
    # it, and nearer than one of its neighbours (a constant distance is no approach)
    d = np.linalg.norm(rel, axis=1)
    knot = (slope1[:-1] <= 0) & (slope0[1:] >= 0) & ((d[:-2] > d[1:-1]) | (d[2:] > d[1:-1]))
    for j in np.flatnonzero(knot) + 1:
        found.append((float(np.linalg.norm(rel[j])), float(ts[j])))
    return min(found) if found else None


def _interp(track: UavTrack, ts: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.column_stack([np.interp(ts, track.t_s, track.enu[:, k]) for k in range(3)])


def _flight_windows(a: UavTrack, b: UavTrack) -> list[tuple[float, float]]:
    """When at least one of ``a`` and ``b`` is in flight: one or two intervals [s]."""
    spans = sorted(w for w in (in_flight(a), in_flight(b)) if w is not None)
    if len(spans) == 2 and spans[1][0] <= spans[0][1]:
        return [(spans[0][0], max(spans[0][1], spans[1][1]))]
    return spans


def _pair_in_flight(a: UavTrack, b: UavTrack) -> tuple[float, float] | None:
    found = [got for lo, hi in _flight_windows(a, b)
             if (got := pair_closest_approach(a, b, lo, hi)) is not None]
    return min(found) if found else None


def separation(tracks: Mapping[str, UavTrack], flying: bool = False) -> Separation:
    """Closest approach of every pair of UAVs, overall and per UAV.

    Args:
        flying: the closest approaches in flight (see the module docstring) instead of the
            minimum distances over the whole run.
    """
    ids = sorted(tracks)
    per: dict[str, float] = dict.fromkeys(ids, math.inf)
    best: Pair | None = None
    for i, ua in enumerate(ids):
        for ub in ids[i + 1 :]:
            if flying:
                got = _pair_in_flight(tracks[ua], tracks[ub])
            else:
                got = pair_min_distance(tracks[ua], tracks[ub])
            if got is None:
                continue
            d, t = got
            per[ua] = min(per[ua], d)
            per[ub] = min(per[ub], d)
            if best is None or d < best.distance_m:
                best = Pair(d, t, (ua, ub))
    return Separation(best, per)


def threat_hits(
    tracks: Mapping[str, UavTrack], threats: Sequence[ThreatCircle]
) -> dict[str, ThreatHit]:
    """UAVs with at least one sample horizontally inside a threat circle."""
    out: dict[str, ThreatHit] = {}
    for uav, tr in sorted(tracks.items()):
        inside_any = np.zeros(len(tr.t_s), dtype=bool)
        first_threat = np.full(len(tr.t_s), "", dtype=object)
        for th in threats:
            d = np.hypot(tr.enu[:, 0] - th.center[0], tr.enu[:, 1] - th.center[1])
            inside = d < th.radius_m
            first_threat[inside & ~inside_any] = th.name
            inside_any |= inside
        if inside_any.any():
            k = int(np.argmax(inside_any))
            out[uav] = ThreatHit(int(inside_any.sum()), float(tr.t_s[k]), str(first_threat[k]))
    return out


# --------------------------------------------------------------------------- events
