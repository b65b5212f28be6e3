"""``swarmplan plan MISSION.yaml``: plan the fleet offline, exactly as the swarm would.

Runs Algorithm 1 (planners.framework.solve: MCTS allocation, then each UAV's Know-PSO plan in
priority order against those before it) on the mission's fleet starts, and writes the
CONTRACTS.md plan JSON and, on request, a picture, one QGroundControl plan per UAV and a
GeoJSON file. Bad input (an invalid mission, an empty fleet, an output that cannot be written)
exits 2 before anything is planned or written.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from agent.mission.config import Mission, MissionError, load_mission
from planners.scene import Trajectory

__all__ = ["PlanLike", "add_arguments", "plan_document", "run", "summary_lines"]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


class ViolationLike(Protocol):
    """planners.planning.Violation, as far as the report needs it."""

    @property
    def kind(self) -> str: ...
    @property
    def detail(self) -> str: ...


class ResultLike(Protocol):
    """planners.planning.PlanResult, as far as the report needs it."""

    @property
    def trajectory(self) -> Trajectory | None: ...
    @property
    def violations(self) -> Sequence[ViolationLike]: ...


class PlanLike(Protocol):
    """planners.framework.FleetPlan, as far as the report needs it."""

    @property
    def allocation(self) -> Mapping[str, str]: ...
    @property
    def objective(self) -> float: ...
    @property
    def allocation_time_s(self) -> float: ...
    @property
    def results(self) -> Mapping[str, ResultLike]: ...
    @property
    def plan_time_s(self) -> Mapping[str, float]: ...
    @property
    def min_separation_m(self) -> float: ...


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the sub-command's arguments."""
    parser.add_argument("mission", metavar="MISSION.yaml", help="the mission to plan")
    parser.add_argument("--json", type=Path, metavar="F", help="write the plan JSON to F")
    parser.add_argument("--png", type=Path, metavar="F", help="draw the plan into F (PNG)")
    parser.add_argument("--qgc", type=Path, metavar="DIR",
                        help="write one QGroundControl .plan file per UAV into DIR")
    parser.add_argument("--geojson", type=Path, metavar="F",
                        help="write trajectories and areas as GeoJSON to F")
    parser.add_argument("--seed", type=int, metavar="N",
                        help="override allocation.seed (the round's shared seed)")



TRACK_STEP_S = 0.5
"""``track_enu_t``'s sampling period [s] (CONTRACTS.md: at least every 0.5 s)."""


def _timing(traj: Trajectory) -> dict[str, Any]:
    """``times_s`` and ``track_enu_t`` of a trajectory timed by the flight model (none at
    constant speed): when each waypoint is reached, and ``[t_s, e, n, u]`` every 0.5 s from
    the departure to the stop at the target."""
    if traj.timing is None:
        return {}
    ts = [*np.arange(traj.depart_s, traj.arrive_s, TRACK_STEP_S).tolist(), traj.arrive_s]
    track = [[round(t, 3), *(round(float(c), 3) for c in traj.position_at(t))] for t in ts]
    return {"times_s": [round(float(t), 3) for t in traj.times()], "track_enu_t": track}


def _round(values: Any, decimals: int) -> list[Any]:
    rounded: list[Any] = np.round(np.asarray(values, dtype=np.float64), decimals).tolist()
    return rounded


def _finite_or_none(x: float) -> float | None:
    return round(float(x), 3) if math.isfinite(x) else None


def plan_document(mission: Mission, plan: PlanLike, seed: int) -> dict[str, Any]:
    """The CONTRACTS.md ``plan --json`` document for a solved fleet.

    ENU in metres rounded to the millimetre; geodetic (lat, lon) in degrees to 1e-9 and
    altitude AMSL = origin.alt + up.
    """
    scene = mission.scene
    uavs: dict[str, Any] = {}
    for uav in mission.fleet:
        result = plan.results[uav.id]
        traj = result.trajectory
        entry: dict[str, Any] = {
            "channel": plan.allocation[uav.id],
            "speed_m_s": scene.speed_m_s,
            "depart_s": traj.depart_s if traj is not None else 0.0,
            "feasible": traj is not None and not result.violations,
            "violations": [{"kind": v.kind, "detail": v.detail} for v in result.violations],
        }
        if traj is not None:
            geo = mission.origin.to_geodetic(traj.waypoints)
            entry.update(
                speed_m_s=traj.speed_m_s,
                waypoints_enu=_round(traj.waypoints, 3),
                waypoints_geodetic=[[round(lat, 9), round(lon, 9), round(alt, 3)]
                                    for lat, lon, alt in geo.tolist()],
                length_m=round(traj.length_m, 3),
                **_timing(traj),
            )
        else:
            entry.update(waypoints_enu=[], waypoints_geodetic=[], length_m=None)
        entry["plan_time_s"] = round(float(plan.plan_time_s.get(uav.id, 0.0)), 4)
        uavs[uav.id] = entry
    o = mission.origin
    return {
        "mission": mission.name,
        "origin": {"lat": o.lat, "lon": o.lon, "alt": o.alt},
        "safe_distance_m": scene.safe_distance_m,
        "cruise_altitude_m": scene.cruise_altitude_m,
        "seed": seed,
        "threats": [{"name": t.name, "center_enu": list(t.center), "radius_m": t.radius_m}
                    for t in scene.threats],
        "channels": [{"name": c.name, "gate_enu": [list(p) for p in c.gate], "value": c.value}
                     for c in scene.channels],
        "allocation": {u.id: plan.allocation[u.id] for u in mission.fleet},
        "objective": round(float(plan.objective), 6),
        "allocation_time_s": round(float(plan.allocation_time_s), 4),
        "uavs": uavs,
        "min_separation_m": _finite_or_none(plan.min_separation_m),
        "feasible": all(u["feasible"] for u in uavs.values()),
    }


def summary_lines(mission: Mission, doc: Mapping[str, Any], wall_s: float) -> list[str]:
    """The terminal summary: allocation matrix (as the paper's Tables 1-3), lengths, times."""
    channels = [c.name for c in mission.scene.channels]
    ids = list(doc["uavs"])
    w_id = max(len("UAV"), *(len(i) for i in ids))
    widths = [max(3, len(c)) for c in channels]
    lines = [f"{doc['mission']}: {len(ids)} UAVs over {len(channels)} channels, objective "
             f"{doc['objective']:.4f} (eq. 1), seed {doc['seed']}", ""]
    lines.append("  ".join([f"{'UAV':<{w_id}}", *(f"{c:>{w}}" for c, w in zip(channels, widths,
                                                                                strict=True))]))
    for uav_id in ids:
        chosen = doc["allocation"][uav_id]
        cells = [f"{int(c == chosen):>{w}}" for c, w in zip(channels, widths, strict=True)]
        lines.append("  ".join([f"{uav_id:<{w_id}}", *cells]))
    lines.append("")
    lines.append(f"{'UAV':<{w_id}}  {'channel':<10} {'length_m':>9} {'plan_time_s':>11}  status")
    total = 0.0
    for uav_id, u in doc["uavs"].items():
        length = u["length_m"]
        total += length or 0.0
        status = "ok" if u["feasible"] else "INFEASIBLE: " + "; ".join(
            f"{v['kind']} {v['detail']}" for v in u["violations"])
        length_text = f"{length:9.1f}" if length is not None else f"{'-':>9}"
        lines.append(f"{uav_id:<{w_id}}  {u['channel']:<10} {length_text} "
                     f"{u['plan_time_s']:11.3f}  {status}")
    lines.append(f"{'total':<{w_id}}  {'':<10} {total:9.1f}")
    sep = doc["min_separation_m"]
    d_s = doc["safe_distance_m"]
    if sep is None:
        lines.append(f"min separation: - (one UAV), d_s {d_s:g} m")
    else:
        verdict = "ok" if sep >= d_s else "BELOW d_s"
        lines.append(f"min separation: {sep:.1f} m, d_s {d_s:g} m: {verdict}")
    plan_times = [u["plan_time_s"] for u in doc["uavs"].values()]
    lines.append(f"time: allocation {doc['allocation_time_s']:.3f} s, planning "
                 f"{sum(plan_times):.3f} s in all (slowest UAV {max(plan_times):.3f} s), "
                 f"wall {wall_s:.2f} s")
    return lines


def _check_outputs(args: argparse.Namespace) -> list[str]:
    errors: list[str] = []
    for flag in ("json", "png", "geojson"):
        path: Path | None = getattr(args, flag)
        if path is None:
            continue
        if path.is_dir():
            errors.append(f"--{flag} {path}: is a directory; give a file name")
        elif not path.parent.is_dir():
            errors.append(f"--{flag} {path}: directory {path.parent} does not exist")
    if args.qgc is not None and args.qgc.exists() and not args.qgc.is_dir():
        errors.append(f"--qgc {args.qgc}: exists and is not a directory")
    if args.png is not None and importlib.util.find_spec("matplotlib") is None:
        errors.append("--png needs matplotlib: pip install 'swarmplan[plot]'")
    if args.seed is not None and args.seed < 0:
        errors.append(f"--seed {args.seed}: must be >= 0")
    return errors


def _bad_input(source: str, errors: Sequence[str]) -> int:
    print(f"{source}: {len(errors)} error{'s' if len(errors) != 1 else ''}", file=sys.stderr)
    for line in errors:
        print(f"  {line}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _write_outputs(args: argparse.Namespace, mission: Mission, doc: dict[str, Any]) -> None:
    if args.json is not None:
        args.json.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    if args.qgc is not None:
        from agent.export.qgc import write_qgc_plans

        for path in write_qgc_plans(mission, doc, args.qgc):
            print(f"wrote {path}")
    if args.geojson is not None:
        from agent.export.geojson import geojson_document

        text = json.dumps(geojson_document(mission, doc), indent=1) + "\n"
        args.geojson.write_text(text, encoding="utf-8")
        print(f"wrote {args.geojson}")
    if args.png is not None:
        from agent.export.plot import draw_plan

        draw_plan(mission, doc, args.png)
        print(f"wrote {args.png}")


def run(args: argparse.Namespace) -> int:
    """Plan ``args.mission`` and write what was asked for."""
    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        return _bad_input(args.mission, exc.errors)
    errors = _check_outputs(args)  # an empty fleet is an invalid mission already
    if errors:
        return _bad_input(args.mission, errors)
    try:
        # Imported by name so that this module loads (and type-checks) without the planners.
        solve = importlib.import_module("planners.framework").solve
    except ImportError as exc:  # pragma: no cover - only before planners.framework exists
        print(f"swarmplan plan: the planner is not available: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    alloc = mission.allocation
    if args.seed is not None:
        alloc = dataclasses.replace(alloc, seed=args.seed)
    started = time.perf_counter()
    plan = solve(mission.scene, mission.starts(), mission.target_slots, alloc, mission.planner)
    wall_s = time.perf_counter() - started
    doc = plan_document(mission, plan, alloc.seed)
    if args.qgc is not None:
        args.qgc.mkdir(parents=True, exist_ok=True)
    _write_outputs(args, mission, doc)
    print("\n".join(summary_lines(mission, doc, wall_s)))
    if not doc["feasible"]:
        print("swarmplan plan: some UAVs have no feasible trajectory (see above)",
              file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK
