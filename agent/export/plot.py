"""The picture of a plan: threats, gates, geofence, areas and every UAV's trajectory.

Drawn in the conventions of :mod:`agent.export.style`, the same as the ``sim`` picture's: a
colour per UAV (its channel in the legend), circles for starts and stars for targets, each named
beside them, and a cross at both ends of the closest approach between two UAVs under the plan's
timing, with its distance. Matplotlib (the ``plot`` extra) is imported only here and only when
drawing, with the Agg backend, so the onboard agent never loads it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agent.export import style
from agent.mission.config import Mission
from planners.safety import min_separation
from planners.scene import Trajectory

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ClosestApproach", "closest_approach", "draw_plan", "plan_figure"]

_LISTED = 6
"""Up to this many UAVs are named beside a gate; beyond, they are counted."""
_LEGEND_UAVS = 10
"""Up to this many UAVs have a legend entry; beyond, their names at the ends must do."""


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


def plan_figure(mission: Mission, doc: Mapping[str, Any], title: str | None = None) -> Figure:
    """The picture of the plan JSON ``doc`` of ``mission``, as a matplotlib figure (Agg).

    Args:
        title: the figure title; default the mission name, fleet size and separation.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    scene = mission.scene
    colour = style.uav_colours(doc["uavs"])
    fig, ax = plt.subplots(figsize=(11, 7), dpi=110)
    style.draw_geofence(ax, scene.geofence.polygon)
    style.draw_threats(ax, scene.threats)
    for area, name in ((mission.start_area, "start area"), (mission.target_area, "target area")):
        ax.add_patch(Circle(area.center, area.radius_m, fill=False, ls=":", lw=1.0,
                            edgecolor="0.4"))
        ax.annotate(name, (area.center[0], area.center[1] - area.radius_m), ha="center",
                    va="top", color="0.35", fontsize=8)
    who = {}
    for ch in scene.channels:
        members = [u for u, c in doc["allocation"].items() if c == ch.name]
        who[ch.name] = ", ".join(members) if len(members) <= _LISTED else f"{len(members)} UAVs"
    style.draw_gates(ax, scene.channels, who)
    ends = {}
    for uav_id, u in doc["uavs"].items():
        wp = np.asarray(u["waypoints_enu"], dtype=np.float64)
        if len(wp) < 2:
            continue
        c = colour[uav_id]
        label = f"{uav_id} ({u['channel']})" if len(doc["uavs"]) <= _LEGEND_UAVS else None
        ax.plot(wp[:, 0], wp[:, 1], color=c, marker=".", ms=4, lw=1.6, label=label, zorder=3)
        ax.plot(*wp[0, :2], marker=style.START_MARKER, color=c, ms=6, zorder=4)
        ax.plot(*wp[-1, :2], marker=style.TARGET_MARKER, color=c, ms=10, zorder=4)
        ends[uav_id] = ((float(wp[0, 0]), float(wp[0, 1])), (float(wp[-1, 0]), float(wp[-1, 1])))
    nearest = closest_approach(doc)
    if nearest is not None:
        a, b, d_m, t_s = nearest
        trajs = _trajectories(doc)
        style.mark_closest(ax, trajs[a].position_at(t_s), trajs[b].position_at(t_s), d_m,
                           f"closest approach {d_m:.1f} m ({a}-{b}, t = {t_s:.1f} s)")
    style.legend_keys(ax)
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
    travel = np.subtract(mission.target_area.center, mission.start_area.center)
    style.name_ends(ax, ends, colour, (float(travel[0]), float(travel[1])))
    return fig


def draw_plan(mission: Mission, doc: Mapping[str, Any], path: Path,
              title: str | None = None) -> None:
    """Draw the plan JSON ``doc`` of ``mission`` into the PNG ``path`` (:func:`plan_figure`)."""
    import matplotlib.pyplot as plt

    fig = plan_figure(mission, doc, title)
    try:
        fig.savefig(path, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
