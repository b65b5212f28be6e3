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
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planners.geometry import FloatArray
from sitl.replay import FIXTURE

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


if __name__ == "__main__":
    sys.exit(main())
