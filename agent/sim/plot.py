"""The ``sim --png`` picture: planned paths, the flown ground truth over them, faults and replans.

Drawn with matplotlib's Agg backend, imported only when a picture is asked for, so that the
onboard agent and a plain ``sim`` never load it. Planned paths come from the agents' own
``plan`` events (older plans faint, the last one dashed); the flown track is solid; a cross marks
where a fault hit (for a join: where the UAV appeared), a triangle where a UAV's vehicle
accepted a new mission after its first, and a line the closest flown approach in flight (the
report's ``min_separation_in_flight_*``: not the parked formation at the starts).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agent.sim.mission import MissionView
from agent.sim.report import Event
from agent.sim.track import UavTrack

__all__ = ["draw_sim"]


def _position_at(track: UavTrack, t_s: float) -> tuple[float, float] | None:
    if not len(track.t_s) or t_s < track.t_s[0] - 1e-9:
        return None
    return (
        float(np.interp(t_s, track.t_s, track.enu[:, 0])),
        float(np.interp(t_s, track.t_s, track.enu[:, 1])),
    )


def draw_sim(
    path: str | Path,
    mission: MissionView,
    report: Mapping[str, Any],
    tracks: Mapping[str, UavTrack],
) -> None:
    """Write the picture of a run (its ``--report`` document) to ``path`` as a PNG (metres on
    both axes, equal aspect, legend)."""
    events: Sequence[Event] = report["events"]
    faults: Sequence[Mapping[str, Any]] = report["faults"]
    s = report["summary"]
    closest = None
    if s.get("min_separation_in_flight_uavs") is not None:
        a, b = s["min_separation_in_flight_uavs"]
        closest = (a, b, float(s["min_separation_in_flight_m"]),
                   float(s["min_separation_in_flight_t_s"]))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(10, 6), dpi=120)
    try:
        scene = mission.scene
        if scene is not None:
            poly = np.array((*scene.geofence.polygon, scene.geofence.polygon[0]))
            ax.plot(poly[:, 0], poly[:, 1], color="0.6", lw=0.8, label="geofence")
            for ch in scene.channels:
                (ax_, ay), (bx, by) = ch.gate
                ax.plot([ax_, bx], [ay, by], color="tab:green", lw=2, alpha=0.6)
                ax.annotate(ch.name, ch.midpoint, fontsize=7, color="tab:green")
        for th in mission.threats:
            ax.add_patch(Circle(th.center, th.radius_m, color="tab:red", alpha=0.15))
            ax.annotate(th.name, th.center, ha="center", fontsize=8, color="tab:red")
        uavs = sorted(set(tracks) | {str(e.get("uav")) for e in events if e.get("kind") == "plan"})
        cmap = plt.get_cmap("tab10" if len(uavs) <= 10 else "tab20")
        color = {u: cmap(i % cmap.N) for i, u in enumerate(uavs)}
        for u in uavs:
            plans = [
                e
                for e in events
                if e.get("kind") == "plan"
                and e.get("uav") == u
                and e.get("observer", u) == u
                and isinstance(e.get("waypoints_enu"), list)
            ]
            for k, p in enumerate(plans):
                w = np.asarray(p["waypoints_enu"], dtype=float)
                last = k == len(plans) - 1
                ax.plot(
                    w[:, 0],
                    w[:, 1],
                    ls="--" if last else ":",
                    lw=1.0,
                    alpha=0.9 if last else 0.4,
                    color=color[u],
                    label=f"{u} planned ({p.get('channel', '?')})" if last else None,
                )
            tr = tracks.get(u)
            if tr is not None and len(tr.t_s):
                ax.plot(tr.enu[:, 0], tr.enu[:, 1], lw=1.8, color=color[u], label=f"{u} flown")
                ax.plot(*tr.enu[0, :2], "o", color=color[u], ms=4)
                ax.plot(*tr.enu[-1, :2], "s", color=color[u], ms=4)
                accepted = [
                    e
                    for e in events
                    if e.get("kind") == "mission_accepted"
                    and e.get("observer") == u
                    and e.get("uav", u) == u
                ]
                for e in accepted[1:]:
                    at = _position_at(tr, float(e["t_s"]))
                    if at is not None:
                        ax.plot(*at, "^", color=color[u], ms=7, mec="k", mew=0.5)
        for f in faults:
            tr = tracks.get(str(f["uav"]))
            at = None
            if tr is not None and len(tr.t_s):
                # a joiner's track begins after the join: mark where it appeared
                at = _position_at(tr, max(float(f["t_s"]), float(tr.t_s[0])))
            if at is not None:
                ax.plot(*at, "x", color="k", ms=10, mew=2)
                ax.annotate(
                    f"{f['kind']} {f['uav']}",
                    at,
                    xytext=(5, 5),
                    textcoords="offset points",
                    fontsize=8,
                )
        if closest is not None:
            a, b, d_m, t_s = closest
            pa = _position_at(tracks[a], t_s) if a in tracks else None
            pb = _position_at(tracks[b], t_s) if b in tracks else None
            if pa is not None and pb is not None:
                ax.plot(
                    [pa[0], pb[0]],
                    [pa[1], pb[1]],
                    color="k",
                    lw=1.2,
                    marker="D",
                    ms=3,
                    label=f"closest flown in flight {d_m:.1f} m ({a}-{b}, t = {t_s:.1f} s)",
                )
        ax.plot([], [], "^", color="0.5", mec="k", label="replan accepted")
        ax.plot([], [], "x", color="k", label="fault")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_title(f"{mission.name}: planned (dashed) and flown (solid)")
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
        fig.tight_layout()
        fig.savefig(str(path), format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
