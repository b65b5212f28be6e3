"""Shortest routes among circular threats (planners.visibility), made flyable
(planners.routes), and the departure delay that clears them (planners.waits)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from planners.geometry import polyline_crosses_segment, segment_circle_distance
from planners.routes import flyable_polyline, route_through
from planners.safety import min_separation
from planners.scene import Channel, Trajectory
from planners.shortest import shortest_around_circle
from planners.visibility import Circles, shortest_path, shortest_through_gate
from planners.waits import first_clear_delay

coord = st.floats(-400.0, 400.0)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(sy=coord, ty=coord, r=st.floats(50.0, 300.0), top=st.booleans())
def test_one_circle_and_a_gate_beside_it_give_the_analytic_shortest(
        sy: float, ty: float, r: float, top: bool) -> None:
    start, target, center = (0.0, sy), (1400.0, ty), (700.0, 0.0)
    assume(math.dist(start, center) > r + 1 and math.dist(target, center) > r + 1)
    sign = 1.0 if top else -1.0
    gate = ((700.0, sign * r), (700.0, sign * (r + 1.5 * r)))
    route = shortest_through_gate(start, target, gate, Circles.of([center], [r]))
    assert route is not None
    expected, _ = shortest_around_circle(start, target, center, r, "left" if top else "right")
    # the gate may force a little more than the free tangent-arc-tangent when the natural
    # path misses it (then it bends at the gate's inner end)
    assert route.length_m >= expected - 1e-3
    if abs(route.length_m - expected) > 1e-3:
        assert not polyline_crosses_segment(
            shortest_around_circle(start, target, center, r, "left" if top else "right")[1],
            np.array(gate))
    assert polyline_crosses_segment(route.polyline(), np.array(gate))


@st.composite
def scenes(draw: st.DrawFn) -> tuple[Circles, tuple[float, float], tuple[float, float]]:
    n = draw(st.integers(1, 4))
    centers: list[tuple[float, float]] = []
    radii: list[float] = []
    for _ in range(n):
        c = (draw(st.floats(200.0, 1200.0)), draw(st.floats(-400.0, 400.0)))
        r = draw(st.floats(30.0, 150.0))
        if all(math.dist(c, c2) > r + r2 + 5.0 for c2, r2 in zip(centers, radii, strict=True)):
            centers.append(c)
            radii.append(r)
    circles = Circles.of(centers, radii)
    start = (0.0, draw(coord))
    target = (1400.0, draw(coord))
    return circles, start, target


@settings(max_examples=60, deadline=None, derandomize=True)
@given(scene=scenes())
def test_a_shortest_path_keeps_out_of_every_circle_and_its_flyable_form_too(
        scene: tuple[Circles, tuple[float, float], tuple[float, float]]) -> None:
    circles, start, target = scene
    route = shortest_path(start, target, circles)
    assert route is not None
    dense = route.polyline(math.radians(1.0))
    flown = flyable_polyline(route, 15.0)
    chord = 1.0 - math.cos(math.radians(0.5))  # a chord of the dense arc dips this much
    for path, dip in ((dense, chord), (flown, 1e-9)):
        for c, r in zip(circles.centers, circles.radii, strict=True):
            d = float(segment_circle_distance(path[:-1], path[1:], c).min())
            assert d >= r * (1.0 - dip) - 1e-6
    straight = math.dist(start, target)
    assert straight - 1e-6 <= route.length_m
    flown_len = float(np.hypot(*np.diff(flown, axis=0).T).sum())
    assert route.length_m - 1e-3 <= flown_len <= route.length_m * 1.01 + 1e-3
    # the arcs' polygons turn gently (a bend at a route's point may be sharper)
    turns = []
    for a, b, c in zip(flown, flown[1:], flown[2:], strict=False):
        u, v = b - a, c - b
        turns.append(math.degrees(abs(math.atan2(u[0] * v[1] - u[1] * v[0], u @ v))))
    arc_vertices = [t for t in turns if t < 15.0 + 1e-6]
    assert len(arc_vertices) >= len(turns) - 2 * max(len(circles), 1)


def _traj(uav: str, pts: list[tuple[float, float]], depart_s: float = 0.0) -> Trajectory:
    return Trajectory(uav, np.array([[x, y, 30.0] for x, y in pts]), speed_m_s=10.0,
                      depart_s=depart_s)


def test_the_first_clear_delay_lets_a_crossing_peer_pass_first() -> None:
    own = _traj("me", [(0.0, 0.0), (400.0, 0.0)])
    # a peer crossing the own path at e = 200 m: it is there at t = 20 s; we would be at 20 s
    peer = _traj("p", [(200.0, -200.0), (200.0, 200.0)])
    assert min_separation(own, peer)[0] < 1.0
    delay = first_clear_delay(own, [peer], 30.0, 30.0, 0.5)
    assert delay is not None and 0.0 < delay <= 30.0
    waited = Trajectory("me", own.waypoints, speed_m_s=10.0, depart_s=delay)
    assert min_separation(waited, peer)[0] >= 30.0 - 1e-6
    if delay >= 0.5:
        earlier = Trajectory("me", own.waypoints, speed_m_s=10.0, depart_s=delay - 0.5)
        assert min_separation(earlier, peer)[0] < 30.0  # the smallest such delay
    parked = _traj("q", [(200.0, 5.0), (200.0, 5.0)])
    assert first_clear_delay(own, [parked], 30.0, 30.0, 0.5) is None  # no wait helps


def test_a_peer_passing_the_hovering_own_uav_needs_only_the_still_clearance() -> None:
    # The own UAV hovers at (0, 0) until it leaves at t = 60 s; a peer flies by 27 m north of
    # it at t = 10 s: more than d_s + M/2 (25 m) from a UAV standing still, less than d_s + M.
    own = _traj("me", [(0.0, 0.0), (0.0, -400.0)], depart_s=60.0)
    peer = _traj("p", [(-100.0, 27.0), (100.0, 27.0)])
    assert first_clear_delay(own, [peer], 30.0, 30.0, 0.5) is None  # full clearance: no wait helps
    assert first_clear_delay(own, [peer], 30.0, 30.0, 0.5, still_clearance_m=25.0) == 0.0
    # the same pass while both fly needs the full clearance: the own UAV has to wait
    crossing = _traj("me", [(0.0, 100.0), (0.0, -400.0)])
    delay = first_clear_delay(crossing, [peer], 30.0, 60.0, 0.5, still_clearance_m=25.0)
    assert delay is not None and delay > 0.0


@settings(max_examples=40, deadline=None, derandomize=True)
@given(gap=st.floats(25.5, 29.5), ahead=st.floats(0.0, 60.0))
def test_a_parked_peer_counts_with_the_still_clearance_and_its_flight_with_the_full(
        gap: float, ahead: float) -> None:
    # A peer flies along the own target's row, leaving ``ahead`` s after the own UAV, and
    # parks ``gap`` m beside the own target: parked it needs 25 m, flying 30 m (exact check).
    peer = _traj("p", [(0.0, gap), (400.0, gap)], depart_s=ahead)
    own = _traj("me", [(0.0, -40.0), (400.0, 0.0)])
    delay = first_clear_delay(own, [peer], 30.0, 120.0, 0.5, still_clearance_m=25.0)
    assert delay is not None
    waited = Trajectory("me", own.waypoints, speed_m_s=10.0, depart_s=delay)
    # an independent, dense check: 30 m while both fly, 25 m while either stands still
    for t in np.arange(0.0, max(waited.arrive_s, peer.arrive_s) + 1.0, 0.05):
        both_fly = (waited.depart_s < t < waited.arrive_s) and (peer.depart_s < t < peer.arrive_s)
        gap_now = float(np.linalg.norm(waited.position_at(t) - peer.position_at(t)))
        assert gap_now >= (30.0 if both_fly else 25.0) - 1e-3, t


def test_a_route_through_the_top_gate_passes_the_threat_on_its_north() -> None:
    circles = Circles.of([(700.0, 0.0)], [205.0])
    top = Channel("top", ((700.0, 200.0), (700.0, 500.0)))
    route = route_through((0.0, 20.0), (1400.0, 0.0), top, circles)
    assert route is not None
    xy = flyable_polyline(route)
    assert polyline_crosses_segment(xy, np.array(top.gate))
    assert xy[:, 1].max() == pytest.approx(205.0 / math.cos(math.radians(7.5)), rel=0.05)
    assert route.length_m == pytest.approx(
        shortest_around_circle((0.0, 20.0), (1400.0, 0.0), (700.0, 0.0), 205.0, "left")[0])
