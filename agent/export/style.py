"""What the two pictures (``plan --png`` and ``sim --png``) share, so that they read alike.

The one convention, also the README's:

* each UAV has its own colour (:func:`uav_colours`), the same in the legend, its paths and its
  labels; the channel it takes is named in its legend entry;
* everything that belongs to the scene is neutral: the geofence (grey, dashed), the gates (grey
  bars, their channel's name beside them), the threats (red discs, named);
* a circle is a start, a star a target, each named in a column beside them (:func:`name_ends`);
* a cross at both ends of a black line is the closest approach between two UAVs, its distance
  written beside it (:func:`mark_closest`).

``sim`` adds its own: a triangle where a vehicle accepted a replan, a red square where a fault
hit. Matplotlib is imported only by the functions that draw.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from planners.scene import Channel, Point2

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "CLOSEST_MARKER",
    "FAULT_STYLE",
    "GATE_COLOUR",
    "REPLAN_MARKER",
    "START_MARKER",
    "TARGET_MARKER",
    "draw_gates",
    "draw_geofence",
    "draw_threats",
    "legend_keys",
    "mark_closest",
    "name_ends",
    "uav_colours",
]

START_MARKER = "o"
TARGET_MARKER = "*"
CLOSEST_MARKER = "x"
REPLAN_MARKER = "^"
FAULT_STYLE: Mapping[str, Any] = {"marker": "s", "color": "tab:red", "mec": "k", "mew": 0.8,
                                  "ms": 8, "ls": "none"}
GATE_COLOUR = "0.35"
"""The gates' grey: no UAV's colour (the UAVs take tab10/tab20 colours, none of them grey)."""
_LABEL_GAP_PT = 9.5
"""Vertical distance between two names of a column [pt] (7 pt text)."""
_LABEL_OFFSET_PT = 24.0
"""How far a column of names stands beside the outermost point it names [pt]."""


def uav_colours(uavs: Iterable[str]) -> dict[str, Any]:
    """A colour per UAV, in the order given: tab10 for up to 10 UAVs, tab20 beyond (repeating
    after 20), none of them the gates' grey."""
    import matplotlib

    ids = list(uavs)
    cmap = matplotlib.colormaps["tab10" if len(ids) <= 10 else "tab20"]
    n = int(getattr(cmap, "N", 10))
    # tab10's 8th and tab20's 15th and 16th colours are greys: skip them
    greys = {7} if n == 10 else {14, 15}
    palette = [cmap(k) for k in range(n) if k not in greys]
    return {u: palette[i % len(palette)] for i, u in enumerate(ids)}


def draw_geofence(ax: Axes, polygon: Sequence[Point2]) -> None:
    fence = np.asarray((*polygon, polygon[0]), dtype=np.float64)
    ax.plot(fence[:, 0], fence[:, 1], color="0.4", ls="--", lw=1.0, label="geofence")


def draw_threats(ax: Axes, threats: Iterable[Any]) -> None:
    """Red discs with their names; ``threats`` have ``name``, ``center`` and ``radius_m``."""
    from matplotlib.patches import Circle

    for k, t in enumerate(threats):
        ax.add_patch(Circle(t.center, t.radius_m, facecolor="tab:red", alpha=0.2,
                            edgecolor="tab:red", lw=1.2, label="threat" if k == 0 else None))
        ax.annotate(t.name, t.center, ha="center", va="center", color="darkred", fontsize=8)


def draw_gates(ax: Axes, channels: Iterable[Channel],
               who: Mapping[str, str] | None = None) -> None:
    """Each channel's gate as a grey bar with the channel's name (and ``who[name]``, the UAVs
    that take it) beside its outer end; one legend entry for all."""
    for k, ch in enumerate(channels):
        gate = np.asarray(ch.gate, dtype=np.float64)
        ax.plot(gate[:, 0], gate[:, 1], color=GATE_COLOUR, lw=4, alpha=0.5,
                solid_capstyle="butt", zorder=1.5,
                label="gate of a channel (named beside it)" if k == 0 else None)
        text = ch.name if not who or not who.get(ch.name) else f"{ch.name}: {who[ch.name]}"
        ax.annotate(text, (float(gate[1, 0]), float(gate[1, 1])), xytext=(5, 0),
                    textcoords="offset points", va="center", fontsize=7, color="0.2")


def mark_closest(ax: Axes, a: ArrayLike, b: ArrayLike, distance_m: float,
                 label: str) -> None:
    """The closest approach: a black line between the two UAVs' positions, a cross at each
    end, its distance beside it."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ax.plot([a[0], b[0]], [a[1], b[1]], color="k", lw=1.2, marker=CLOSEST_MARKER, ms=8, mew=1.5,
            zorder=6, label=label)
    ax.annotate(f"{distance_m:.1f} m", ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2), xytext=(10, 10),
                textcoords="offset points", fontsize=8, zorder=6,
                arrowprops={"arrowstyle": "-", "color": "k", "lw": 0.6})


def legend_keys(ax: Axes, *extra: tuple[str, Mapping[str, Any]]) -> None:
    """Grey legend entries for the start and target markers, and ``extra`` (label, style)."""
    ax.plot([], [], START_MARKER, color="0.3", ms=6, ls="none", label="start")
    ax.plot([], [], TARGET_MARKER, color="0.3", ms=10, ls="none", label="target")
    for label, style in extra:
        ax.plot([], [], label=label, **{"color": "0.3", **style})


def _spread(ys: Sequence[float], gap: float) -> list[float]:
    """Positions as near ``ys`` (sorted high to low) as can be with ``gap`` between them,
    centred on them."""
    placed: list[float] = []
    for y in ys:
        placed.append(y if not placed else min(y, placed[-1] - gap))
    shift = float(np.mean(ys) - np.mean(placed)) if placed else 0.0
    return [p + shift for p in placed]


def name_ends(ax: Axes, points: Mapping[str, tuple[Point2 | None, Point2 | None]],
              colours: Mapping[str, Any], towards: Point2) -> None:
    """Name each UAV at its start and its target, in two columns of labels with leader lines.

    The start names stand on the side away from ``towards`` (the direction of travel along
    east), the target names on the other, each label spaced :data:`_LABEL_GAP_PT` from the next,
    so that a formation of starts metres apart stays readable. Call it last, after the axes'
    limits and layout are final: the labels are placed in points on the page.

    Args:
        points: UAV id -> (start, target), either None when unknown [m, ENU].
        towards: a vector along the travel direction (east, north) [m].
    """
    fig = ax.get_figure()
    assert fig is not None
    ax.apply_aspect()
    to_pt = 72.0 / fig.dpi
    east = towards[0] >= 0.0
    for which, side_left in ((0, east), (1, not east)):
        named = [(u, p) for u, ends in points.items() if (p := ends[which]) is not None]
        if not named:
            continue
        xy = ax.transData.transform(np.asarray([p for _, p in named], dtype=np.float64)) * to_pt
        order = np.argsort(-xy[:, 1], kind="stable")
        ys = _spread([float(xy[k, 1]) for k in order], _LABEL_GAP_PT)
        column = (xy[:, 0].min() - _LABEL_OFFSET_PT) if side_left else (
            xy[:, 0].max() + _LABEL_OFFSET_PT)
        for k, y in zip(order, ys, strict=True):
            uav, p = named[int(k)]
            ax.annotate(uav, (float(p[0]), float(p[1])),
                        xytext=(column - xy[k, 0], y - xy[k, 1]), textcoords="offset points",
                        ha="right" if side_left else "left", va="center", fontsize=7,
                        color=colours.get(uav, "k"), zorder=7,
                        arrowprops={"arrowstyle": "-", "lw": 0.5, "color": colours.get(uav, "k"),
                                    "shrinkA": 1, "shrinkB": 2})
