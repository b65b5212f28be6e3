"""The human summary of a ``swarmplan sim`` run, printed after the flight.

Times are labelled with their clock: ``sim t`` is the shared simulated clock of the report and
the track (it runs ``--speedup`` times faster than wall time and starts when the vehicles do),
``wall`` is real time; fault times are given both ways, since ``--kill-agent ID@T`` counts wall
seconds after the go.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from agent.sim.report import PLAN_CAUSES

__all__ = ["print_summary"]


def _separation_lines(s: Mapping[str, Any]) -> list[str]:
    """In flight first (what the plans had to keep), then the whole run if that is closer."""
    d_s = s["safe_distance_m"]
    lines = []

    def verdict(d_m: float) -> str:
        return "ok" if d_m >= d_s else "VIOLATED"

    if s.get("min_separation_in_flight_m") is not None:
        a, b = s["min_separation_in_flight_uavs"]
        d_m = s["min_separation_in_flight_m"]
        lines.append(
            f"  min flown separation {d_m:.1f} m in flight ({a}-{b} at sim "
            f"t={s['min_separation_in_flight_t_s']:.1f} s), d_s {d_s:g} m: {verdict(d_m)}\n"
        )
    if s["min_separation_m"] is not None and (
        s.get("min_separation_in_flight_m") is None
        or s["min_separation_m"] < s["min_separation_in_flight_m"]
    ):
        a, b = s["min_separation_uavs"]
        d_m = s["min_separation_m"]
        lines.append(
            f"  min separation {d_m:.1f} m over the whole run, the formation at the starts and "
            f"targets included ({a}-{b} at sim t={s['min_separation_t_s']:.1f} s), "
            f"d_s {d_s:g} m: {verdict(d_m)}\n"
        )
    return lines


def _plan_lines(causes: Mapping[str, int]) -> list[str]:
    """How many plans the agents made and why; what each cause but ``first`` means."""
    if not causes:
        return []
    total = sum(causes.values())
    out = [f"  plans {total}: " + ", ".join(f"{n} {c}" for c, n in causes.items()) + "\n"]
    out.extend(f"    {c}: {PLAN_CAUSES[c]}\n" for c in causes if c != "first" and c in PLAN_CAUSES)
    return out


def _fault_when(f: Mapping[str, Any]) -> str:
    wall = f.get("after_go_wall_s")
    sim = f"sim t={f['fault_t_s']:.1f} s"
    return sim if wall is None else f"{wall:.1f} s wall after the go ({sim})"


def print_summary(out: TextIO, report: dict[str, Any], logs: Path | None) -> None:
    """The human summary: verdict, separation, threats, epochs, replans, a per-UAV table."""
    s = report["summary"]
    uavs = report["uavs"]
    live = [u for u, e in uavs.items() if e["agent"] == "running"]
    reached = [u for u in live if uavs[u]["reached_target"]]
    w = out.write
    w(
        f"\nswarmplan sim {report['mission']}: {'OK' if s['ok'] else 'FAILED'}  "
        f"({len(reached)}/{len(live)} surviving UAVs reached their targets; ended: {s['ended']}, "
        f"{s['wall_s']:.1f} s wall, x{report['speedup']:g})\n"
    )
    for line in _separation_lines(s):
        w(line)
    inside = "no sample inside" if s["threat_ok"] else f"{s['threat_samples']} samples inside"
    w(f"  threats: {inside}\n")
    timing = s.get("timing")
    if timing is not None:
        w(f"  timing at x{report['speedup']:g}: {'kept up' if timing['kept_up'] else 'NOT KEPT UP'}"
          f" (agent loop up to {timing['agent_loop_lag_max_s']:.2f} s late, vehicles lost "
          f"{timing['vehicle_time_lost_s']:.1f} s of simulated time)\n")
    if s["epochs"]:
        w(
            f"  epochs {s['epochs'][0]}..{s['epochs'][-1]}: digests "
            f"{'agree' if s['digests_agree'] else 'DISAGREE'}\n"
        )
    for line in _plan_lines(s.get("plans_by_cause", {})):
        w(line)
    when = {(f["kind"], f["uav"], f["t_s"]): f.get("after_go_wall_s") for f in report["faults"]}
    for f in s["replan_worst_wall_s"]:
        worst = f["all_accepted_wall_s"]
        f = {**f, "after_go_wall_s": when.get((f["fault"], f["uav"], f["fault_t_s"]))}
        w(
            f"  {f['fault']} {f['uav']} at {_fault_when(f)}: "
            + (
                f"every survivor's new mission accepted after {worst:.2f} s wall "
                f"({f['all_accepted_since_detection_wall_s'] or 0.0:.2f} s after detection)\n"
                if worst is not None
                else "not every survivor got a new mission accepted\n"
            )
        )
        for r in s["replans"]:
            if (r["fault"], r["uav"], r["fault_t_s"]) != (f["fault"], f["uav"], f["fault_t_s"]):
                continue
            parts = [
                f"{k} {r[k + '_wall_s']:.3f}"
                for k in ("detection", "epoch", "allocation", "planning", "upload")
                if r[k + "_wall_s"] is not None
            ]
            w(f"    {r['survivor']:<8} " + (", ".join(parts) or "no replan seen") + " (wall s)\n")
    w(
        f"  {'uav':<8} {'reached':<8} {'plans':>5} {'missions':>8} {'epoch':>6} "
        f"{'sep_flying_m':>12} {'sep_all_m':>9} {'threat':<7} agent/vehicle\n"
    )
    for u, e in uavs.items():
        flying, sep = (
            "-" if e.get(k) is None else f"{e[k]:.1f}"
            for k in ("min_separation_in_flight_m", "min_separation_m")
        )
        plans = sum(e.get("plans_by_cause", {}).values())
        w(
            f"  {u:<8} {str(e['reached_target']).lower():<8} {plans:>5} "
            f"{e['missions_uploaded']:>8} "
            f"{e['final_epoch'] if e['final_epoch'] is not None else '-':>6} {flying:>12} "
            f"{sep:>9} {str(e['entered_threat']).lower():<7} {e['agent']}/{e['vehicle']}\n"
        )
    for p in s["problems"]:
        w(f"  problem: {p}\n")
    if logs is not None:
        w(f"  logs, events and tracks: {logs}\n")
    out.flush()
