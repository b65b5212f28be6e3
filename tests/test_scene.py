"""Trajectory timing follows the contract: depart, constant speed, hold at the end."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.scene import Channel, Trajectory


def test_trajectory_timing_and_hold() -> None:
    wps = np.array([[0, 0, 30], [300, 400, 30], [300, 500, 30]])
    traj = Trajectory("uav1", wps, speed_m_s=10.0, depart_s=5.0)
    assert traj.length_m == pytest.approx(600.0)
    assert traj.arrive_s == pytest.approx(65.0)
    np.testing.assert_allclose(traj.position_at(0.0), [0, 0, 30])
    np.testing.assert_allclose(traj.position_at(30.0), [150, 200, 30])
    np.testing.assert_allclose(traj.position_at(1000.0), [300, 500, 30])


def test_trajectory_is_read_only_and_validated() -> None:
    traj = Trajectory("uav1", np.array([[0, 0, 30], [1, 0, 30]]), speed_m_s=1.0)
    with pytest.raises(ValueError):
        traj.waypoints[0, 0] = 5.0
    with pytest.raises(ValueError):
        Trajectory("uav1", np.array([[0, 0, 30]]), speed_m_s=1.0)
    with pytest.raises(ValueError):
        Trajectory("uav1", np.array([[0, 0, 30], [1, 0, 30]]), speed_m_s=0.0)


def test_channel_midpoint() -> None:
    assert Channel("top", ((700.0, 200.0), (700.0, 500.0))).midpoint == (700.0, 350.0)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(t0=st.floats(-10, 400), speed=st.floats(1, 20))
def test_clip_keeps_the_future_exactly(t0: float, speed: float) -> None:
    traj = Trajectory("a", np.array([[0, 0, 30], [300, 100, 30], [600, -50, 30], [900, 0, 30]],
                                    dtype=float), speed_m_s=speed, depart_s=5.0)
    clipped = traj.clip_from(t0)
    for t in np.linspace(max(t0, traj.depart_s), traj.arrive_s + 10, 40):
        np.testing.assert_allclose(clipped.position_at(float(t)), traj.position_at(float(t)),
                                   atol=1e-6)
