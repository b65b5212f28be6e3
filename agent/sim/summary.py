"""The human summary of a ``swarmplan sim`` run, printed after the flight."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TextIO

__all__ = ["print_summary"]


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
    if s["min_separation_m"] is not None:
        a, b = s["min_separation_uavs"]
        w(
            f"  min flown separation {s['min_separation_m']:.1f} m ({a}-{b} at "
            f"t={s['min_separation_t_s']:.1f} s), "
            f"d_s {s['safe_distance_m']:g} m: {'ok' if s['separation_ok'] else 'VIOLATED'}\n"
        )
    inside = "no sample inside" if s["threat_ok"] else f"{s['threat_samples']} samples inside"
    w(f"  threats: {inside}\n")
    if s["epochs"]:
        w(
            f"  epochs {s['epochs'][0]}..{s['epochs'][-1]}: digests "
            f"{'agree' if s['digests_agree'] else 'DISAGREE'}\n"
        )
    for f in s["replan_worst_wall_s"]:
        worst = f["all_accepted_wall_s"]
        w(
            f"  {f['fault']} {f['uav']} at t={f['fault_t_s']:.1f} s: "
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
        f"  {'uav':<8} {'reached':<8} {'missions':>8} {'epoch':>6} {'min_sep_m':>10} "
        f"{'threat':<7} agent/vehicle\n"
    )
    for u, e in uavs.items():
        sep = "-" if e["min_separation_m"] is None else f"{e['min_separation_m']:.1f}"
        w(
            f"  {u:<8} {str(e['reached_target']).lower():<8} {e['missions_uploaded']:>8} "
            f"{e['final_epoch'] if e['final_epoch'] is not None else '-':>6} {sep:>10} "
            f"{str(e['entered_threat']).lower():<7} {e['agent']}/{e['vehicle']}\n"
        )
    for p in s["problems"]:
        w(f"  problem: {p}\n")
    if logs is not None:
        w(f"  logs, events and tracks: {logs}\n")
    out.flush()
