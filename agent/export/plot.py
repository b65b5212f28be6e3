"""The picture of a plan: threats, gates, geofence, areas and every UAV's trajectory.

Trajectories are coloured by channel, with each UAV's start (circle) and target (star); the
closest approach between any two UAVs is marked with its distance. ``sim`` passes the flown
ground truth as ``tracks``: it is drawn solid over the planned paths, which turn dashed.
Matplotlib (the ``plot`` extra) is imported only here and only when drawing, with the Agg
backend, so the onboard agent never loads it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from agent.mission.config import Mission
from planners.safety import min_separation
from planners.scene import Trajectory

__all__ = ["ClosestApproach", "closest_approach", "draw_plan"]

_LISTED = 6
"""Up to this many UAVs are named on the map and in the legend; beyond, they are counted."""

ClosestApproach = tuple[str, str, float, float]
"""(uav_a, uav_b, distance_m, t_s) of the nearest pass between two UAVs."""


def _trajectories(doc: Mapping[str, Any]) -> dict[str, Trajectory]:
    return {uav_id: Trajectory(uav_id, u["waypoints_enu"], speed_m_s=u["speed_m_s"],
                               depart_s=u["depart_s"])
            for uav_id, u in doc["uavs"].items() if len(u["waypoints_enu"]) >= 2}


def closest_approach(doc: Mapping[str, Any]) -> ClosestApproach | None:
    """The pair of UAVs that come closest under the plan's timing, or None for < 2 UAVs."""
    trajs = _trajectories(doc)
    best: ClosestApproach | None = None
    for a, b in itertools.combinations(sorted(trajs), 2):
        d, t = min_separation(trajs[a], trajs[b])
        if best is None or d < best[2]:
            best = (a, b, d, t)
    return best


def draw_plan(mission: Mission, doc: Mapping[str, Any], path: Path,
              tracks: Mapping[str, ArrayLike] | None = None, title: str | None = None) -> None:
    """Draw the plan JSON ``doc`` of ``mission`` into the PNG ``path``.

    Args:
        tracks: optional flown positions per UAV, (k, 2+) ENU rows [m].
        title: the figure title; default the mission name and fleet size.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    scene = mission.scene
    cmap = plt.get_cmap("tab10")
    colour = {c.name: cmap(k % 10) for k, c in enumerate(scene.channels)}
    fig, ax = plt.subplots(figsize=(11, 7), dpi=110)
    try:
        fence = np.asarray((*scene.geofence.polygon, scene.geofence.polygon[0]))
        ax.plot(fence[:, 0], fence[:, 1], color="0.3", ls="--", lw=1.0, label="geofence")
        for k, t in enumerate(scene.threats):
            ax.add_patch(Circle(t.center, t.radius_m, facecolor="tab:red", alpha=0.22,
                                edgecolor="tab:red", lw=1.5,
                                label="threat" if k == 0 else None))
            ax.annotate(t.name, t.center, ha="center", va="center", color="darkred")
        for area, name in ((mission.start_area, "start area"),
                           (mission.target_area, "target area")):
            ax.add_patch(Circle(area.center, area.radius_m, fill=False, ls=":", lw=1.0,
                                edgecolor="0.4"))
            ax.annotate(name, (area.center[0], area.center[1] - area.radius_m), ha="center",
                        va="top", color="0.35", fontsize=8)
        for ch in scene.channels:
            gate = np.asarray(ch.gate)
            members = [u for u, c in doc["allocation"].items() if c == ch.name]
            who = ", ".join(members) if len(members) <= _LISTED else f"{len(members)} UAVs"
            ax.plot(gate[:, 0], gate[:, 1], color=colour[ch.name], lw=5, alpha=0.45,
                    solid_capstyle="butt", label=f"channel {ch.name}: {who or 'unused'}")
        for uav_id, u in doc["uavs"].items():
            wp = np.asarray(u["waypoints_enu"], dtype=np.float64)
            if len(wp) < 2:
                continue
            c = colour.get(u["channel"], "k")
            planned_style = {"ls": "--", "lw": 1.0, "alpha": 0.7} if tracks else {"lw": 1.6}
            ax.plot(wp[:, 0], wp[:, 1], color=c, marker=".", ms=4, **planned_style)
            ax.plot(*wp[0, :2], marker="o", color=c, ms=6)
            ax.plot(*wp[-1, :2], marker="*", color=c, ms=10)
            if len(doc["uavs"]) <= _LISTED:
                ax.annotate(uav_id, (float(wp[0, 0]), float(wp[0, 1])), xytext=(-6, 0),
                            textcoords="offset points", ha="right", va="center", fontsize=8,
                            color=c)
            if tracks and uav_id in tracks:
                flown = np.asarray(tracks[uav_id], dtype=np.float64)
                ax.plot(flown[:, 0], flown[:, 1], color=c, lw=1.8)
        nearest = closest_approach(doc)
        if nearest is not None:
            a, b, d_m, t_s = nearest
            trajs = _trajectories(doc)
            pa, pb = trajs[a].position_at(t_s), trajs[b].position_at(t_s)
            ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color="k", lw=1.2, marker="x", ms=8,
                    label=f"closest approach {d_m:.1f} m ({a}-{b}, t = {t_s:.1f} s)")
            ax.annotate(f"{d_m:.1f} m", ((pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2),
                        xytext=(8, 8), textcoords="offset points", fontsize=9,
                        arrowprops={"arrowstyle": "-", "color": "k", "lw": 0.6})
        ax.plot([], [], "o", color="0.3", label="start")
        ax.plot([], [], "*", color="0.3", ms=10, label="target")
        if tracks:
            ax.plot([], [], color="0.3", lw=1.8, label="flown")
            ax.plot([], [], color="0.3", ls="--", lw=1.0, label="planned")
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.grid(True, lw=0.4, alpha=0.5)
        sep = doc.get("min_separation_m")
        sep_text = f", min separation {sep:.1f} m" if isinstance(sep, int | float) and \
            math.isfinite(sep) else ""
        ax.set_title(title or f"{mission.name}: {len(doc['uavs'])} UAVs, d_s "
                              f"{scene.safe_distance_m:g} m{sep_text}")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
        fig.tight_layout()
        fig.savefig(path, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
