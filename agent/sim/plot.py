"""The ``sim --png`` picture: planned paths over the flown ground truth, faults and replans.

Drawn with matplotlib's Agg backend, imported only when a picture is asked for, so that the
onboard agent and a plain ``sim`` never load it, and in the conventions of
:mod:`agent.export.style` that the ``plan`` picture shares: a colour per UAV, circles for
starts and stars for targets (named beside them), grey gates, and a cross at both ends of the
closest approach (here: the closest flown approach in flight, from the report's summary).

Planned paths come from the agents' own ``plan`` events: the last one dashed, older ones
dotted, both drawn over the flown track, a wide pale band. A triangle marks where a UAV's
vehicle accepted a replan (a mission after its first); the legend counts them by the cause of
their plan. A red square marks where a fault hit (for a join: where the UAV appeared).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agent.export import style
from agent.sim.mission import MissionView
from agent.sim.report import Event, last_own_plan
from agent.sim.track import UavTrack

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["draw_sim", "replan_causes", "sim_figure"]


def _position_at(track: UavTrack, t_s: float) -> tuple[float, float] | None:
    if not len(track.t_s) or t_s < track.t_s[0] - 1e-9:
        return None
    return (
        float(np.interp(t_s, track.t_s, track.enu[:, 0])),
        float(np.interp(t_s, track.t_s, track.enu[:, 1])),
    )


def _own(e: Event, kind: str, uav: str) -> bool:
    return bool(e.get("kind") == kind and e.get("observer") == uav and e.get("uav", uav) == uav)


def replan_causes(events: Sequence[Event], uav: str) -> list[tuple[Event, str]]:
    """``uav``'s accepted replans (each ``mission_accepted`` after its first) with the cause of
    the plan each carried (its ``plan`` event of the same epoch and revision)."""
    cause = {
        (e.get("epoch"), e.get("revision")): str(e.get("cause") or "unknown")
        for e in events
        if _own(e, "plan", uav)
    }
    accepted = sorted((e for e in events if _own(e, "mission_accepted", uav)),
                      key=lambda e: float(e["t_s"]))
    return [(e, cause.get((e.get("epoch"), e.get("revision")), "unknown")) for e in accepted[1:]]


def _replans_label(counts: Mapping[str, int]) -> str:
    if not counts:
        return "replan accepted (none)"
    words = {"first": "first of a new epoch"}
    parts = [f"{n} {words.get(c, c)}" for c, n in sorted(counts.items(), key=lambda kv: -kv[1])]
    return "replan accepted: " + ", ".join(parts)


def _draw_uav(ax: Axes, u: str, c: Any, events: Sequence[Event], track: UavTrack | None,
              counts: dict[str, int]
              ) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """One UAV's plans, track and replans; returns its start and target (or None)."""
    plans = [e for e in events if _own(e, "plan", u) and isinstance(e.get("waypoints_enu"), list)]
    last = last_own_plan(events, u)
    channel = last.get("channel", "?") if last is not None else "?"
    ax.plot([], [], color=c, lw=2.0, label=f"{u} ({channel})")
    for k, p in enumerate(plans):
        w = np.asarray(p["waypoints_enu"], dtype=float)
        final = k == len(plans) - 1
        ax.plot(w[:, 0], w[:, 1], ls="--" if final else ":", lw=1.2 if final else 0.8,
                alpha=1.0 if final else 0.6, color=c, zorder=3 if final else 2.5)
    start: tuple[float, float] | None = None
    if track is not None and len(track.t_s):
        ax.plot(track.enu[:, 0], track.enu[:, 1], lw=4.0, alpha=0.3, color=c, zorder=2,
                solid_capstyle="round")
        start = (float(track.enu[0, 0]), float(track.enu[0, 1]))
        for e, cause in replan_causes(events, u):
            at = _position_at(track, float(e["t_s"]))
            if at is not None:
                counts[cause] = counts.get(cause, 0) + 1
                ax.plot(*at, style.REPLAN_MARKER, color=c, ms=7, mec="k", mew=0.5, zorder=5)
    elif plans:
        w0 = plans[0]["waypoints_enu"][0]
        start = (float(w0[0]), float(w0[1]))
    if start is not None:
        ax.plot(*start, style.START_MARKER, color=c, ms=6, zorder=4)
    raw = last.get("target_enu") if last is not None else None
    target = (float(raw[0]), float(raw[1])) if isinstance(raw, list) and len(raw) >= 2 else None
    if target is not None:
        ax.plot(*target, style.TARGET_MARKER, color=c, ms=10, zorder=4)
    return start, target


def sim_figure(
    mission: MissionView, report: Mapping[str, Any], tracks: Mapping[str, UavTrack]
) -> Figure:
    """The picture of a ``sim`` run from its ``--report`` document and the ground truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    events: Sequence[Event] = report["events"]
    faults: Sequence[Mapping[str, Any]] = report["faults"]
    summary: Mapping[str, Any] = report["summary"]
    fig, ax = plt.subplots(figsize=(10, 6), dpi=120)
    scene = mission.scene
    uavs = sorted(set(tracks) | {str(e.get("uav")) for e in events if e.get("kind") == "plan"})
    colour = style.uav_colours(uavs)
    if scene is not None:
        style.draw_geofence(ax, scene.geofence.polygon)
        style.draw_gates(ax, scene.channels)
    style.draw_threats(ax, mission.threats)
    counts: dict[str, int] = {}
    ends = {u: _draw_uav(ax, u, colour[u], events, tracks.get(u), counts) for u in uavs}
    for f in faults:
        tr = tracks.get(str(f["uav"]))
        at = None
        if tr is not None and len(tr.t_s):
            # a joiner's track begins after the join: mark where it appeared
            at = _position_at(tr, max(float(f["t_s"]), float(tr.t_s[0])))
        if at is not None:
            ax.plot(*at, zorder=6, **style.FAULT_STYLE)
            ax.annotate(f"{f['kind']} {f['uav']}", at, xytext=(6, -10),
                        textcoords="offset points", fontsize=7)
    pair = summary.get("min_separation_in_flight_uavs")
    if pair is not None:
        a, b = pair
        d_m, t_s = float(summary["min_separation_in_flight_m"]), float(
            summary["min_separation_in_flight_t_s"])
        pa = _position_at(tracks[a], t_s) if a in tracks else None
        pb = _position_at(tracks[b], t_s) if b in tracks else None
        if pa is not None and pb is not None:
            style.mark_closest(ax, pa, pb, d_m, f"closest flown approach in flight {d_m:.1f} m "
                                                f"({a}-{b}, sim t = {t_s:.1f} s)")
    extra: list[tuple[str, Mapping[str, Any]]] = [
        ("flown (ground truth)", {"lw": 4.0, "alpha": 0.3}),
        ("last plan", {"ls": "--", "lw": 1.2}),
    ]
    if any(len([e for e in events if _own(e, "plan", u)]) > 1 for u in uavs):
        extra.append(("earlier plans", {"ls": ":", "lw": 0.8}))
    extra.append((_replans_label(counts), {"marker": style.REPLAN_MARKER, "mec": "k",
                                           "ls": "none"}))
    if faults:
        extra.append(("fault", dict(style.FAULT_STYLE)))
    style.legend_keys(ax, *extra)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{mission.name}: last plans (dashed) over the flown tracks")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    fig.tight_layout()
    targets = [t for _, t in ends.values() if t is not None]
    starts = [s for s, _ in ends.values() if s is not None]
    travel = np.mean(targets, axis=0) - np.mean(starts, axis=0) if targets and starts else (1, 0)
    style.name_ends(ax, ends, colour, (float(travel[0]), float(travel[1])))
    return fig


def draw_sim(
    path: str | Path,
    mission: MissionView,
    report: Mapping[str, Any],
    tracks: Mapping[str, UavTrack],
) -> None:
    """Write the picture (:func:`sim_figure`) as a PNG to ``path``."""
    import matplotlib.pyplot as plt

    fig = sim_figure(mission, report, tracks)
    try:
        fig.savefig(str(path), format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
