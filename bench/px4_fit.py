"""How closely the flight model flies like PX4: ``python -m bench.px4_fit [--write-fixture]``.

Reads the recordings of real PX4 (``--recordings``, default ``/work/shared/px4-reference/
dynamics``: LOCAL_POSITION_NED at 30 Hz, the events of each flight and the items flown) or, when
they are not there, the derived fixture ``tests/data/px4_dynamics.json`` that
``--write-fixture`` makes from them. Prints:

1. sitl vs PX4 per scenario: horizontal distance at equal time since the start command
   (p50 / p95 / max) and the time to the last waypoint as a ratio of PX4's;
2. predictor vs PX4: the predicted arrival at each waypoint minus PX4's reached event;
3. the passing speed at each turn angle: PX4 / sitl / predictor;
4. the acceptance-radius trade-off for R = 2, 5, 10, 20 m: flown time over the constant-speed
   time, cross-track error (the corner cut) and passing speeds, from the recordings where there
   are some and from the model for all.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from planners.flight_model import DEFAULT_MODEL, FlightModel
from planners.flight_predict import Prediction, predict
from planners.flight_takeoff import predict_takeoff
from planners.geometry import FloatArray, point_segment_distance
from sitl.replay import (
    ALTITUDE_M,
    FIXTURE,
    Flown,
    Scenario,
    compare,
    fly_in_process,
    load_fixture,
    parse_scenarios,
)

RECORDINGS = Path("/work/shared/px4-reference/dynamics")
SESSIONS = ("", "radii/", "plans/")
"""Sub-folders of the recordings, each one PX4 session with its own clock and events."""
TRACK_HZ = 5.0
"""Rate of the fixture's track."""


# ---------------------------------------------------------------- reading the recordings


def _read_csv(path: Path) -> FloatArray:
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    cols = ("t_s", "east_m", "north_m", "up_m", "ve_m_s", "vn_m_s", "vu_m_s", "seq")
    return np.array([[float(r[c]) for c in cols] for r in rows], dtype=np.float64)


def _events(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _reached(events: list[dict[str, Any]], start: int, n: int) -> list[float | None]:
    """First MISSION_ITEM_REACHED of each waypoint after event ``start``: PX4 reports the index
    of the DO_CHANGE_SPEED after waypoint j (2j + 1), and the last waypoint's own index too."""
    out: dict[int, float] = {}
    for e in events[start + 1:]:
        if e["kind"] in ("uploaded", "started"):
            break
        if e["kind"] == "reached":
            j = int(e["seq"]) // 2
            out.setdefault(j, float(e["t_s"]))
    return [out.get(j) for j in range(n)]


def read_recordings(root: Path = RECORDINGS) -> dict[str, dict[str, Any]]:
    """Every recorded mission flight as a fixture entry (times relative to its start)."""
    out: dict[str, dict[str, Any]] = {}
    for session in SESSIONS:
        legs = json.loads((root / session / "legs.json").read_text())
        events = _events(root / session / "events.jsonl")
        for name, leg in legs.items():
            path = root / session / f"{name}.csv"
            if not path.exists():
                continue  # s3_leg: flown only to set up s3_reupload
            starts = [i for i, e in enumerate(events)
                      if e["kind"] == "started" and e.get("scenario") == name]
            i0 = starts[0]
            t0 = float(events[i0]["t_s"])
            data = _read_csv(path)
            if data[0, 0] > t0 + 1.0:
                continue
            wps = np.array(leg["waypoints_enu"], dtype=np.float64)
            reached = _reached(events, i0, len(wps))
            t = data[:, 0] - t0
            k0 = int(np.searchsorted(t, 0.0))
            armed = any(e["kind"] == "armed" and abs(float(e["t_s"]) - t0) < 1.0 for e in events)
            end = (reached[-1] - t0 if reached[-1] is not None else t[-1]) + 10.0
            grid = np.arange(0.0, min(end, t[-1]), 1.0 / TRACK_HZ)
            track = {key: np.round(np.interp(grid, t, data[:, col]), 2).tolist()
                     for key, col in (("east_m", 1), ("north_m", 2), ("up_m", 3))}
            speed = np.hypot(data[:, 4], data[:, 5])
            passing: list[float | None] = []
            for j, r in enumerate(reached):
                if r is None:
                    passing.append(None)
                    continue
                near = np.flatnonzero(np.abs(t - (r - t0)) <= 5.0)
                dist = np.hypot(data[near, 1] - wps[j, 0], data[near, 2] - wps[j, 1])
                passing.append(round(float(speed[near[np.argmin(dist)]]), 2))
            entry: dict[str, Any] = {
                "session": session.rstrip("/") or "dynamics",
                "waypoints_enu": np.round(wps, 3).tolist(),
                "speed_m_s": float(leg["speed_m_s"]),
                "acceptance_radius_m": float(leg["acceptance_radius_m"]),
                "start": {
                    "position_enu": np.round(data[k0, 1:4], 2).tolist(),
                    "velocity_en": np.round(data[k0, 4:6], 2).tolist(),
                    "on_ground": bool(armed),
                },
                "speed_commands": [[round(float(e["t_s"]) - t0, 3), float(e["speed"])]
                                   for e in events[i0 + 1:] if e["kind"] == "set_speed"
                                   and float(e["t_s"]) - t0 < end],
                "reached_s": [None if r is None else round(r - t0, 3) for r in reached],
                "passing_m_s": passing,
                "track": {"t_s": np.round(grid, 2).tolist(), **track},
            }
            if name == "s3_reupload":
                before = np.array(legs["s3_leg"]["waypoints_enu"], dtype=np.float64)
                entry["before"] = {"waypoints_enu": before.tolist(),
                                   "upload_east_m": round(float(data[k0, 1]), 1)}
            out[name] = entry
    return out


def write_fixture(root: Path = RECORDINGS, path: Path = FIXTURE) -> None:
    """Derive the fixture from the recordings."""
    scenarios = read_recordings(root)
    doc = {
        "source": "real PX4 main @02e73e3b6f, px4_sitl_default, SIH quadx, default parameters, "
                  "flown through MAVSDK 4.1.0; derived by bench/px4_fit.py --write-fixture",
        "clock": "seconds since the start command (start_mission); track at 5 Hz, ENU metres "
                 "relative to home (47.397742, 8.545594, 488 m)",
        "scenarios": scenarios,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    print(f"wrote {path} ({len(scenarios)} scenarios, {path.stat().st_size // 1024} KiB)")


# ---------------------------------------------------------------- the tables


def _scenarios(root: Path) -> tuple[dict[str, Scenario], str]:
    if (root / "legs.json").exists():
        return parse_scenarios(read_recordings(root)), f"the recordings in {root}"
    return load_fixture(), f"the fixture {FIXTURE.relative_to(FIXTURE.parents[2])}"


def _prediction(sc: Scenario, model: FlightModel) -> tuple[FloatArray, Prediction]:
    """The predictor on a recorded mission as PX4 flew it (the first leg at MPC_XY_CRUISE
    unless the vehicle starts at the first item, a take-off climb first)."""
    start = np.array(sc.start[:2])
    at_first = math.dist(start, sc.waypoints[0]) <= sc.accept_radius_m
    first = None if at_first or sc.moving_start else model.default_cruise_m_s
    velocity = np.array(sc.start_velocity) if sc.moving_start else None
    climb = predict_takeoff(ALTITUDE_M, model).reached_s if sc.on_ground else 0.0
    pr = predict(np.vstack([start, sc.waypoints]), sc.speed_m_s, sc.accept_radius_m, velocity,
                 model, first)
    return pr.waypoint_times_s[1:] + climb, pr


def _closest_speeds(waypoints: FloatArray, t: FloatArray, track: FloatArray,
                    reached: Sequence[float | None]) -> list[float]:
    """Speed at the closest approach to each waypoint (within 5 s of its reached time)."""
    v = np.hypot(*np.gradient(track[:, :2], t, axis=0).T)
    out = []
    for wp, r in zip(waypoints, reached, strict=True):
        if r is None:
            out.append(math.nan)
            continue
        near = np.flatnonzero(np.abs(t - r) <= 5.0)
        if len(near) == 0:
            out.append(math.nan)
            continue
        d = np.hypot(track[near, 0] - wp[0], track[near, 1] - wp[1])
        out.append(float(v[near[np.argmin(d)]]))
    return out


def _cross_track(waypoints: FloatArray, t: FloatArray, track: FloatArray, t0: float,
                 t1: float) -> float:
    """Largest horizontal distance of the track from the waypoint polyline in [t0, t1] [m]."""
    keep = (t >= t0) & (t <= t1)
    pts = track[keep, :2]
    a, b = waypoints[:-1], waypoints[1:]
    d = point_segment_distance(pts[:, None, :], a[None], b[None])
    return float(d.min(axis=1).max()) if len(pts) else math.nan


TURNS_DEG = (15, 30, 45, 60, 90, 120)
"""The corners mission turns left by these at its waypoints 1..6 (s2 flies a 0-degree one
first)."""


def _table_sitl(scs: dict[str, Scenario], model: FlightModel) -> dict[str, Flown]:
    print("## sitl vs PX4: horizontal distance at equal time since the start command")
    print(f"{'scenario':<24} {'p50 m':>6} {'p95 m':>6} {'max m':>6} {'last wp':>8}")
    flown: dict[str, Flown] = {}
    for name, sc in scs.items():
        state = replace(_start(sc), config=replace(_start(sc).config, model=model))
        f = fly_in_process(sc, state=state)
        flown[name] = f
        fit = compare(sc, f.t_s, f.track, f.reached_s)
        print(f"{name:<24} {fit.p50_m:6.2f} {fit.p95_m:6.2f} {fit.max_m:6.2f} "
              f"{fit.last_ratio:8.3f}")
    print("last wp: the time to reach the last waypoint over PX4's")
    print()
    return flown


def _start(sc: Scenario) -> Any:
    from sitl import replay

    return replay._start_state(sc, 0.05)


def _table_predictor(scs: dict[str, Scenario], model: FlightModel) -> None:
    print("## predictor vs PX4: predicted arrival minus PX4's reached event, per waypoint [s]")
    for name, sc in scs.items():
        if sc.speed_commands:
            print(f"{name:<24} (speed commands in flight: the predictor flies one speed)")
            continue
        times, _ = _prediction(sc, model)
        px4 = np.array([math.nan if r is None else r for r in sc.reached_s])
        e = times - px4
        print(f"{name:<24} max |e| {np.nanmax(np.abs(e)):4.2f}: "
              + " ".join(f"{x:+.1f}" for x in e))
    print()


def _table_passing(scs: dict[str, Scenario], flown: dict[str, Flown],
                   model: FlightModel) -> None:
    print("## passing speed at the closest approach, by turn: PX4 / sitl / predictor [m/s]")
    rows = [("s2_corners_8", 2.0, 1), ("a_corners_8_r5", 5.0, 1), ("a_corners_8_r10", 10.0, 1),
            ("a_corners_8_r20", 20.0, 1)]  # (scenario, R, index of the 15-degree corner)
    print(f"{'R m':>4} " + " ".join(f"{d:>15}" for d in TURNS_DEG))
    for name, radius, first in rows:
        sc, f = scs[name], flown[name]
        px4 = sc.passing_m_s
        sim = _closest_speeds(sc.waypoints, f.t_s, f.track, f.reached_s)
        times, pr = _prediction(sc, model)
        vp = np.hypot(*np.gradient(pr.points[:, :2], pr.times_s, axis=0).T)
        pred = []
        for j, wp in enumerate(sc.waypoints):
            near = np.flatnonzero(np.abs(pr.times_s - times[j]) <= 5.0)
            d = np.hypot(pr.points[near, 0] - wp[0], pr.points[near, 1] - wp[1])
            pred.append(float(vp[near[np.argmin(d)]]) if len(near) else math.nan)
        cells = []
        for i in range(len(TURNS_DEG)):
            j = first + i  # the corner turning by TURNS_DEG[i]
            p = px4[j] if j < len(px4) and px4[j] is not None else math.nan
            cells.append(f"{p:4.1f} /{sim[j]:4.1f} /{pred[j]:4.1f}")
        print(f"{radius:4.0f} " + " ".join(f"{c:>15}" for c in cells))
    print("(s2 at R = 2 m; its 0-degree first waypoint, after the first leg at MPC_XY_CRUISE: "
          f"PX4 {scs['s2_corners_8'].passing_m_s[0]:.1f} m/s)")
    print()


def _corners(radius: float) -> FloatArray:
    """The corners mission of the recordings: 7 legs of 120 m, turning left 15..120 deg."""
    pts = [np.array([120.0, 0.0])]
    heading = 0.0
    pts.append(pts[-1] + 120.0 * np.array([math.cos(heading), math.sin(heading)]))
    for turn in TURNS_DEG:
        heading += math.radians(turn)
        pts.append(pts[-1] + 120.0 * np.array([math.cos(heading), math.sin(heading)]))
    return np.array(pts)


def _table_radius(scs: dict[str, Scenario], model: FlightModel) -> None:
    print("## acceptance radius: the corners mission (7 legs of 120 m, turns 15..120 deg) at "
          "8 m/s from a hover at its first waypoint")
    print("flown / constant-speed time (840 m at 8 m/s = 105 s), largest cross-track error "
          "(the corner cut), passing speeds at 15 / 30 / 45 / 60 / 90 / 120 deg")
    print(f"{'R m':>4} {'source':<10} {'time ratio':>10} {'cross m':>8}  passing m/s")
    recorded = {2.0: "s2_corners_8", 5.0: "a_corners_8_r5", 10.0: "a_corners_8_r10",
                20.0: "a_corners_8_r20"}
    for radius in (2.0, 5.0, 10.0, 20.0):
        wps = _corners(radius)
        constant = 840.0 / 8.0
        name = recorded[radius]
        sc = scs[name]
        r = sc.reached_s
        if r[0] is not None and r[-1] is not None:
            ratio = (r[-1] - r[0]) / constant
            cross = _cross_track(sc.waypoints, sc.track_t_s, sc.track, r[0], r[-1])
            pv = list(sc.passing_m_s[1:7])
            note = (f" (s2: from its wp 0, passed at {sc.passing_m_s[0]:.1f} m/s, not a hover)"
                    if name.startswith("s2") else "")
            print(f"{radius:4.0f} {'PX4':<10} {ratio:10.3f} {cross:8.1f}  "
                  + " ".join(f"{x:4.1f}" for x in pv if x is not None) + note)
        sim_sc = Scenario(name=f"corners_r{radius:g}", waypoints=wps, speed_m_s=8.0,
                          accept_radius_m=radius, start=(wps[0, 0], wps[0, 1], ALTITUDE_M),
                          start_velocity=(0.0, 0.0), on_ground=False, speed_commands=(),
                          reached_s=(None,) * len(wps), track_t_s=np.zeros(1),
                          track=np.zeros((1, 3)))
        state = replace(_start(sim_sc), config=replace(_start(sim_sc).config, model=model))
        f = fly_in_process(sim_sc, state=state, limit_s=400.0)
        r_sim = f.reached_s
        if r_sim[0] is not None and r_sim[-1] is not None:
            ratio = (r_sim[-1] - r_sim[0]) / constant
            cross = _cross_track(wps, f.t_s, f.track, r_sim[0], r_sim[-1])
            pv2 = _closest_speeds(wps, f.t_s, f.track, r_sim)[1:7]
            print(f"{radius:4.0f} {'sitl':<10} {ratio:10.3f} {cross:8.1f}  "
                  + " ".join(f"{x:4.1f}" for x in pv2))
        pr = predict(wps, 8.0, radius, model=model)
        ratio = (pr.waypoint_times_s[-1] - pr.waypoint_times_s[0]) / constant
        cross = _cross_track(wps, pr.times_s, pr.points, 0.0, pr.waypoint_times_s[-1])
        speeds = _closest_speeds(wps, pr.times_s, pr.points, list(pr.waypoint_times_s))[1:7]
        print(f"{radius:4.0f} {'predictor':<10} {ratio:10.3f} {cross:8.1f}  "
              + " ".join(f"{x:4.1f}" for x in speeds))
    print()


def main(argv: Sequence[str] | None = None) -> int:
    """Print the fit tables (and write the fixture with ``--write-fixture``)."""
    p = argparse.ArgumentParser(prog="python -m bench.px4_fit",
                                description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--recordings", type=Path, default=RECORDINGS,
                   help="folder of the PX4 recordings (default %(default)s)")
    p.add_argument("--write-fixture", action="store_true",
                   help=f"write {FIXTURE.relative_to(FIXTURE.parents[2])} from the recordings")
    args = p.parse_args(argv)
    if args.write_fixture:
        write_fixture(args.recordings)
        return 0
    scs, source = _scenarios(args.recordings)
    model = DEFAULT_MODEL
    print(f"# the flight model against real PX4 ({source})")
    print()
    flown = _table_sitl(scs, model)
    _table_predictor(scs, model)
    _table_passing(scs, flown, model)
    _table_radius(scs, model)
    return 0


if __name__ == "__main__":
    sys.exit(main())
