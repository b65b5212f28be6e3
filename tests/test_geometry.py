"""Vectorised geometry agrees with brute-force sampling; the timed minimum distance is exact."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.geometry import (
    gate_miss_distance,
    min_distance_timed,
    min_distance_timed_batch,
    point_in_polygon,
    polygon_outside_distance,
    polyline_crosses_segment,
    polyline_inside_polygon,
    polyline_lengths,
    polyline_times,
    segment_circle_distance,
    stack_timed,
    threat_penetration,
)

coord = st.floats(-500.0, 500.0, allow_nan=False)
point = st.tuples(coord, coord)


@settings(max_examples=60, deadline=None)
@given(point, point, point)
def test_segment_circle_distance_matches_sampling(a: tuple[float, float], b: tuple[float, float],
                                                  c: tuple[float, float]) -> None:
    exact = float(segment_circle_distance(np.array(a), np.array(b), np.array(c)))
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    pts = np.array(a) + s * (np.array(b) - np.array(a))
    sampled = float(np.linalg.norm(pts - np.array(c), axis=1).min())
    step = float(np.linalg.norm(np.array(b) - np.array(a))) / 20000
    assert exact <= sampled + 1e-9
    assert sampled <= exact + step + 1e-9


def test_threat_penetration_is_depth_per_segment_and_batched() -> None:
    paths = np.array([[[0.0, 0.0], [200.0, 0.0], [200.0, 100.0]],
                      [[0.0, 50.0], [200.0, 50.0], [200.0, 100.0]]])
    pen = threat_penetration(paths, np.array([[100.0, 0.0]]), np.array([30.0]))
    assert pen.shape == (2, 2, 1)
    np.testing.assert_allclose(pen[:, :, 0], [[30.0, 0.0], [0.0, 0.0]])


def _timed(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    wp = rng.uniform(-100.0, 100.0, (k, 3))
    times = np.sort(rng.uniform(0.0, 60.0, k))
    return wp, times


def _dense_min(wa: np.ndarray, ta: np.ndarray, wb: np.ndarray, tb: np.ndarray,
               grid: np.ndarray) -> float:
    pa = np.stack([np.interp(grid, ta, wa[:, c]) for c in range(3)], axis=1)
    pb = np.stack([np.interp(grid, tb, wb[:, c]) for c in range(3)], axis=1)
    return float(np.linalg.norm(pa - pb, axis=1).min())


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 6), st.integers(2, 6))
def test_timed_min_distance_is_exact_against_dense_sampling(seed: int, ka: int, kb: int) -> None:
    rng = np.random.default_rng(seed)
    wa, ta = _timed(rng, ka)
    wb, tb = _timed(rng, kb)
    d, t = min_distance_timed(wa, ta, wb, tb)
    grid = np.concatenate((np.linspace(-5.0, 65.0, 40001), ta, tb))
    dense = _dense_min(wa, ta, wb, tb, grid)
    assert d <= dense + 1e-9  # never above any sampled instant
    # ...and attained: the reported instant has exactly that distance.
    assert _dense_min(wa, ta, wb, tb, np.array([t])) == np.float64(d) or abs(
        _dense_min(wa, ta, wb, tb, np.array([t])) - d) < 1e-6
    # Dense sampling converges to it (fast relative motion bounds the sampling error).
    seg_speed = max(np.max(np.linalg.norm(np.diff(w, axis=0), axis=1)
                           / np.maximum(np.diff(tt), 1e-9)) for w, tt in ((wa, ta), (wb, tb)))
    assert dense - d <= 2.0 * seg_speed * (70.0 / 40000) + 1e-6


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_batched_timed_distance_equals_pairwise(seed: int) -> None:
    rng = np.random.default_rng(seed)
    batch = [_timed(rng, 5) for _ in range(4)]
    others = [_timed(rng, int(rng.integers(2, 7))) for _ in range(3)]
    got = min_distance_timed_batch(np.stack([w for w, _ in batch]),
                                   np.stack([t for _, t in batch]), stack_timed(others))
    for i, (wa, ta) in enumerate(batch):
        for j, (wb, tb) in enumerate(others):
            assert abs(got[i, j] - min_distance_timed(wa, ta, wb, tb)[0]) < 1e-9


def test_hold_before_departure_and_after_arrival() -> None:
    # b parks at (10, 0) from t=0; a flies through it at t=1 s after leaving (0, 0) at t=0.
    wa = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    wb = np.array([[10.0, 5.0, 0.0], [10.0, 5.0, 0.0]])
    d, t = min_distance_timed(wa, np.array([0.0, 2.0]), wb, np.array([100.0, 100.0]))
    assert abs(d - 5.0) < 1e-12 and abs(t - 1.0) < 1e-12


def test_lengths_and_times() -> None:
    paths = np.array([[[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]]])
    np.testing.assert_allclose(polyline_lengths(paths), [11.0])
    np.testing.assert_allclose(polyline_times(paths, 2.0, 1.0), [[1.0, 3.5, 6.5]])


def test_gate_crossing_and_miss_distance() -> None:
    gate = np.array([[5.0, 0.0], [5.0, 10.0]])
    through = np.array([[0.0, 5.0], [10.0, 5.0]])
    above = np.array([[0.0, 13.0], [10.0, 13.0]])
    short = np.array([[0.0, 5.0], [4.0, 5.0]])
    batch = np.stack((through, above, short))
    np.testing.assert_array_equal(polyline_crosses_segment(batch, gate), [True, False, False])
    np.testing.assert_allclose(gate_miss_distance(batch, gate), [0.0, 3.0, 1.0])


@settings(max_examples=30, deadline=None)
@given(st.lists(point, min_size=2, max_size=5))
def test_crossing_iff_zero_miss(pts: list[tuple[float, float]]) -> None:
    path = np.array(pts)
    gate = np.array([[0.0, -100.0], [0.0, 100.0]])
    crosses = bool(polyline_crosses_segment(path, gate))
    miss = float(gate_miss_distance(path, gate))
    if crosses:
        assert miss <= 1e-9
    elif miss <= 1e-6:  # touching within rounding: the two tests may disagree only here
        return
    else:
        d = np.abs(path[:, 0])  # a path that never reaches the line misses by >= its nearest x
        assert miss >= d.min() - 1e-9 or np.any(path[:-1, 0] * path[1:, 0] <= 0)


U_SHAPE = np.array([[0, 0], [30, 0], [30, 30], [20, 30], [20, 10], [10, 10], [10, 30], [0, 30]],
                   dtype=float)


@settings(max_examples=60, deadline=None)
@given(st.floats(-5, 35), st.floats(-5, 35))
def test_point_in_polygon_against_construction(x: float, y: float) -> None:
    inside_box = 0 < x < 30 and 0 < y < 30
    in_notch = 10 < x < 20 and 10 < y <= 30
    on_edge = min(abs(x - v) for v in (0, 10, 20, 30)) < 1e-6 or min(
        abs(y - v) for v in (0, 10, 30)) < 1e-6
    if on_edge:
        return
    assert bool(point_in_polygon(np.array([x, y]), U_SHAPE)) == (inside_box and not in_notch)
    out = float(polygon_outside_distance(np.array([x, y]), U_SHAPE))
    assert (out == 0.0) == (inside_box and not in_notch)


def test_polyline_inside_polygon_sees_edges_not_just_vertices() -> None:
    across_notch = np.array([[5.0, 20.0], [25.0, 20.0]])  # both ends inside, crosses the notch
    around = np.array([[5.0, 20.0], [5.0, 5.0], [25.0, 5.0], [25.0, 20.0]])
    assert not bool(polyline_inside_polygon(across_notch, U_SHAPE))
    assert bool(polyline_inside_polygon(around, U_SHAPE))
    below = across_notch + np.array([0.0, -15.0])  # runs below the notch
    batch = np.stack((across_notch, below))
    np.testing.assert_array_equal(polyline_inside_polygon(batch, U_SHAPE), [False, True])


def _until_strategy() -> st.SearchStrategy[float]:
    return st.one_of(st.floats(-10.0, 70.0, allow_nan=False), st.just(float("inf")))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 6), st.integers(2, 6), _until_strategy())
def test_windowed_timed_min_distance_is_exact_against_dense_sampling(
        seed: int, ka: int, kb: int, until_s: float) -> None:
    """Up to ``until_s`` only: never above a sampled instant of the window, attained inside it,
    and dense sampling of the window converges to it."""
    rng = np.random.default_rng(seed)
    wa, ta = _timed(rng, ka)
    wb, tb = _timed(rng, kb)
    d, t = min_distance_timed(wa, ta, wb, tb, until_s=until_s)
    hi = min(until_s, 65.0)
    grid = np.concatenate((np.linspace(-15.0, hi, 40001), ta[ta <= hi], tb[tb <= hi]))
    dense = _dense_min(wa, ta, wb, tb, grid)
    assert t <= until_s + 1e-9
    assert d <= dense + 1e-9
    assert abs(_dense_min(wa, ta, wb, tb, np.array([t])) - d) < 1e-6
    seg_speed = max(np.max(np.linalg.norm(np.diff(w, axis=0), axis=1)
                           / np.maximum(np.diff(tt), 1e-9)) for w, tt in ((wa, ta), (wb, tb)))
    assert dense - d <= 2.0 * seg_speed * ((hi + 15.0) / 40000) + 1e-6
    # Restricting the window can only raise the minimum; inf is today's all-time distance.
    assert d >= min_distance_timed(wa, ta, wb, tb)[0] - 1e-12


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(_until_strategy(), min_size=3, max_size=3))
def test_windowed_batched_distance_equals_pairwise(seed: int, until_s: list[float]) -> None:
    rng = np.random.default_rng(seed)
    batch = [_timed(rng, 5) for _ in range(4)]
    others = [_timed(rng, int(rng.integers(2, 7))) for _ in range(3)]
    got = min_distance_timed_batch(np.stack([w for w, _ in batch]),
                                   np.stack([t for _, t in batch]),
                                   stack_timed(others, until_s=until_s))
    for i, (wa, ta) in enumerate(batch):
        for j, (wb, tb) in enumerate(others):
            want = min_distance_timed(wa, ta, wb, tb, until_s=until_s[j])[0]
            assert abs(got[i, j] - want) < 1e-9, (i, j, got[i, j], want)


def test_obstacle_gone_before_the_crossing_does_not_count() -> None:
    # a crosses b's hover point (10, 0) at t = 1 s; b exists only up to t = 0.5 s.
    wa = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    wb = np.array([[10.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    ta, tb = np.array([0.0, 2.0]), np.array([0.0, 0.0])
    d, t = min_distance_timed(wa, ta, wb, tb, until_s=0.5)
    assert abs(d - 5.0) < 1e-12 and abs(t - 0.5) < 1e-12
    assert min_distance_timed(wa, ta, wb, tb)[0] < 1e-12
    batch = min_distance_timed_batch(wa[None], ta[None], stack_timed([(wb, tb)], until_s=[0.5]))
    assert abs(float(batch[0, 0]) - 5.0) < 1e-12
    # Gone before either moves: the distance between the two starts.
    assert abs(min_distance_timed(wa, ta + 5.0, wb, tb + 5.0, until_s=1.0)[0] - 10.0) < 1e-12
