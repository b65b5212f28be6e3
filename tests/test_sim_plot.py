"""The ``sim --png`` picture: drawn, and in the conventions the README and the ``plan`` picture
share (agent.export.style): a colour per UAV, grey gates, named starts and targets, the plans
over the flown tracks, the closest approach in flight as a cross, replans counted by cause."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.sim.mission import MissionView
from agent.sim.report import UavFate, build_report
from agent.sim.track import UavTrack

pytest.importorskip("matplotlib")

from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.text import Annotation, Text

from agent.export.style import CLOSEST_MARKER, GATE_COLOUR
from agent.mission.config import load_mission
from agent.sim.mission import load_mission_view
from agent.sim.plot import draw_sim, sim_figure

ROOT = Path(__file__).resolve().parents[1]
STARTS = {"uav1": 45.0, "uav2": 15.0, "uav3": -15.0, "uav4": -45.0}
"""The paper scene's formation: starts 30 m apart, a few pixels on a 1.7 km wide picture."""


PINCHED = {"uav2", "uav3"}
"""These two close in to 10 m over the threat's middle (x = 700 m) and draw apart again."""


def _y(uav: str, y0: float, x: np.ndarray) -> np.ndarray:
    pinch = (2.0 / 3.0) * np.clip(1.0 - np.abs(x - 700.0) / 700.0, 0.0, 1.0)
    return y0 * (1.0 - pinch) if uav in PINCHED else np.full_like(x, y0)


def _track(uav: str, y0: float, depart_s: float) -> UavTrack:
    """Parked at (0, y0) until ``depart_s``, then east at 10 m/s to (1400, y0), parked there."""
    t = np.arange(0.0, 200.0, 0.5)
    x = np.clip(10.0 * (t - depart_s), 0.0, 1400.0)
    return UavTrack(uav, t, np.column_stack([x, _y(uav, y0, x), np.full_like(t, 30.0)]))


def _plan(uav: str, y0: float, t_s: float, revision: int, cause: str) -> dict[str, Any]:
    xs = np.array([0.0, 700.0, 1400.0])
    wps = [[float(x), float(y), 30.0] for x, y in zip(xs, _y(uav, y0, xs), strict=True)]
    return {"t_s": t_s, "kind": "plan", "observer": uav, "uav": uav, "epoch": 1,
            "revision": revision, "cause": cause, "channel": "top" if y0 > 0 else "bottom",
            "waypoints_enu": wps, "target_enu": [1400.0, y0]}


def _accepted(uav: str, t_s: float, revision: int) -> dict[str, Any]:
    return {"t_s": t_s, "kind": "mission_accepted", "observer": uav, "uav": uav, "epoch": 1,
            "revision": revision}


@pytest.fixture(scope="module")
def run() -> tuple[MissionView, dict[str, Any], dict[str, UavTrack]]:
    """A fault-free paper-4uav run: every UAV departs at t = 10 s; uav1 and uav4 replan twice
    for deviation. Parked, the UAVs are 30 m apart; in flight uav2 and uav3 close in to 10 m."""
    mission = load_mission_view(ROOT / "mission_configs" / "paper-4uav.yaml")
    tracks = {u: _track(u, y0, 10.0) for u, y0 in STARTS.items()}
    events: list[dict[str, Any]] = []
    for u, y0 in STARTS.items():
        events += [_plan(u, y0, 9.0, 0, "first"), _accepted(u, 9.5, 0)]
        if u in ("uav1", "uav4"):
            events += [_plan(u, y0, 40.0, 1, "deviation"), _accepted(u, 41.0, 1),
                       _plan(u, y0, 60.0, 2, "deviation"), _accepted(u, 61.0, 2)]
    report = build_report(
        mission=mission.name, safe_distance_m=5.0, speedup=10.0, events=events, faults=(),
        tracks=tracks, threats=(), fates={u: UavFate("running", "running") for u in tracks},
        ended="all_reached", wall_s=20.0,
    )  # fmt: skip
    return mission, report, tracks


@pytest.fixture(scope="module")
def figure(run: tuple[MissionView, dict[str, Any], dict[str, UavTrack]]) -> Iterator[Figure]:
    import matplotlib.pyplot as plt

    fig = sim_figure(*run)
    fig.canvas.draw()
    yield fig
    plt.close(fig)


def _lines(fig: Figure) -> list[Line2D]:
    return [a for a in fig.axes[0].get_lines() if len(np.atleast_1d(a.get_xdata()))]


def _flown(lines: list[Line2D]) -> list[Line2D]:
    return [ln for ln in lines if ln.get_linewidth() >= 3.0 and ln.get_color() != GATE_COLOUR]


def _box(a: Annotation, renderer: Any) -> Any:
    """The extent of a name's text, without its leader line."""
    return Text.get_window_extent(a, renderer)


def _legend(fig: Figure) -> list[str]:
    legend = fig.axes[0].get_legend()
    assert legend is not None
    return [t.get_text() for t in legend.get_texts()]


def test_png_is_written_and_not_blank(
    run: tuple[MissionView, dict[str, Any], dict[str, UavTrack]], tmp_path: Path
) -> None:
    out = tmp_path / "sim.png"
    draw_sim(out, *run)
    assert out.stat().st_size > 10_000
    import matplotlib.image as mpimg

    img = mpimg.imread(str(out))
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert float(np.std(img[..., :3])) > 0.01  # lines, circles, text: not one flat colour


def test_the_closest_approach_marked_is_the_one_in_flight(
    run: tuple[MissionView, dict[str, Any], dict[str, UavTrack]], figure: Figure
) -> None:
    s = run[1]["summary"]
    assert s["min_separation_m"] == pytest.approx(10.0, abs=0.1)
    assert s["min_separation_in_flight_uavs"] == ["uav2", "uav3"]
    (closest,) = [ln for ln in _lines(figure) if ln.get_marker() == CLOSEST_MARKER]
    xs = np.asarray(closest.get_xdata(), dtype=float)
    assert np.all(xs > 100.0), "the cross is at the parked formation, not in flight"
    assert any(t.startswith("closest flown approach in flight 10.0 m") for t in _legend(figure))


def test_plans_are_drawn_over_the_flown_tracks(figure: Figure) -> None:
    lines = _lines(figure)
    dashed = [ln for ln in lines if ln.get_linestyle() == "--" and ln.get_label() != "geofence"]
    flown = _flown(lines)
    assert len(dashed) == len(flown) == 4
    assert min(ln.get_zorder() for ln in dashed) > max(ln.get_zorder() for ln in flown)
    assert all((ln.get_alpha() or 1.0) < 0.5 for ln in flown)


def test_one_colour_per_uav_and_grey_gates_in_the_legend(figure: Figure) -> None:
    lines = _lines(figure)
    flown = {to_rgba(ln.get_color()) for ln in _flown(lines)}
    assert len(flown) == 4
    gates = [ln for ln in lines if ln.get_color() == GATE_COLOUR]
    assert len(gates) == 2 and not {to_rgba(g.get_color()) for g in gates} & flown
    legend = _legend(figure)
    assert {"start", "target", "gate of a channel (named beside it)"} <= set(legend)
    assert {"uav1 (top)", "uav4 (bottom)"} <= set(legend)


def test_replans_are_counted_by_their_cause(figure: Figure) -> None:
    triangles = [ln for ln in _lines(figure) if ln.get_marker() == "^"]
    assert len(triangles) == 4  # uav1 and uav4 twice each; the first missions are no replans
    assert "replan accepted: 4 deviation" in _legend(figure)


def _named(fig: Figure) -> dict[str, list[Annotation]]:
    out: dict[str, list[Annotation]] = {}
    for a in fig.axes[0].texts:
        if isinstance(a, Annotation) and a.get_text() in STARTS:
            out.setdefault(a.get_text(), []).append(a)
    return out


def test_starts_and_targets_are_named_without_overlap(figure: Figure) -> None:
    named = _named(figure)
    assert set(named) == set(STARTS) and all(len(v) == 2 for v in named.values())
    renderer = figure.canvas.get_renderer()  # type: ignore[attr-defined]
    for end in (0, 1):
        boxes = [_box(named[u][end], renderer) for u in STARTS]
        for i, a in enumerate(boxes):
            for b in boxes[:i]:
                assert not a.overlaps(b), "two names overlap"


def test_a_plan_picture_follows_the_same_conventions(tmp_path: Path) -> None:
    """``plan --png``: a colour per UAV (not per channel), the cross for the closest approach,
    the names at both ends apart."""
    import matplotlib.pyplot as plt

    from agent.export.plot import plan_figure

    mission = load_mission(ROOT / "mission_configs" / "paper-4uav.yaml")
    doc: dict[str, Any] = {"mission": mission.name, "allocation": {}, "uavs": {},
                           "min_separation_m": 30.0}
    for u, y0 in STARTS.items():
        p = _plan(u, y0, 0.0, 0, "first")
        doc["allocation"][u] = p["channel"]
        doc["uavs"][u] = {"channel": p["channel"], "speed_m_s": 10.0, "depart_s": 0.0,
                          "waypoints_enu": p["waypoints_enu"]}
    fig = plan_figure(mission, doc)
    try:
        fig.canvas.draw()
        paths = [ln for ln in _lines(fig)
                 if ln.get_marker() == "." and np.size(ln.get_xdata()) > 2]
        assert len({to_rgba(ln.get_color()) for ln in paths}) == 4  # two per channel, 4 colours
        assert [ln for ln in _lines(fig) if ln.get_marker() == CLOSEST_MARKER]
        assert not [ln for ln in _lines(fig) if ln.get_marker() == "x" and
                    ln.get_marker() != CLOSEST_MARKER]
        assert {"uav1 (top)", "uav3 (bottom)", "start", "target"} <= set(_legend(fig))
        named = _named(fig)
        assert all(len(v) == 2 for v in named.values()) and set(named) == set(STARTS)
        renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
        boxes = [_box(named[u][0], renderer) for u in STARTS]
        assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[:i])
    finally:
        plt.close(fig)
