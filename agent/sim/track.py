"""The ground truth of a ``swarmplan sim`` run: the vehicles' tracks, separation, threats.

The ground truth is what the vehicle simulators wrote (``t_s,uav,lat,lon,alt_m``, one shared
clock), never what the agents claim. Separation is computed between the piecewise-linear
interpolations of two tracks over the time both exist, exactly: on every interval between the
union of their sample times the relative position is linear, so its closest approach has a closed
form. A UAV "enters a threat" when any sample lies horizontally inside a threat circle (threats
are vertical cylinders, as in planning).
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
    "TRACK_HEADER",
    "Pair",
    "Separation",
    "ThreatCircle",
    "ThreatHit",
    "TrackRow",
    "UavTrack",
    "merge_tracks",
    "pair_min_distance",
    "read_track_rows",
    "separation",
    "threat_hits",
    "tracks_enu",
    "write_track_csv",
]

TRACK_HEADER = ("t_s", "uav", "lat", "lon", "alt_m")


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


def pair_min_distance(a: UavTrack, b: UavTrack) -> tuple[float, float] | None:
    """Exact minimum 3-D distance between two linearly interpolated tracks while both exist.

    Returns:
        (distance [m], time [s]) or None when the tracks do not overlap in time.
    """
    lo, hi = max(a.t_s[0], b.t_s[0]), min(a.t_s[-1], b.t_s[-1])
    if lo > hi:
        return None
    ts = np.union1d(a.t_s, b.t_s)
    ts = np.unique(np.concatenate(([lo, hi], ts[(ts >= lo) & (ts <= hi)])))
    rel = _interp(a, ts) - _interp(b, ts)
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


def _interp(track: UavTrack, ts: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.column_stack([np.interp(ts, track.t_s, track.enu[:, k]) for k in range(3)])


def separation(tracks: Mapping[str, UavTrack]) -> Separation:
    """Closest approach of every pair of UAVs, overall and per UAV."""
    ids = sorted(tracks)
    per: dict[str, float] = dict.fromkeys(ids, math.inf)
    best: Pair | None = None
    for i, ua in enumerate(ids):
        for ub in ids[i + 1 :]:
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
