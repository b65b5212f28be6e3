"""The exact hard check names every kind of violation and passes a clean trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from planners.safety import check_trajectory, min_separation
from planners.scene import Channel, Geofence, Scene, Threat, Trajectory

SCENE = Scene(
    threats=(Threat("radar", (700.0, 0.0), 200.0),),
    channels=(Channel("top", ((700.0, 200.0), (700.0, 500.0))),),
    geofence=Geofence(((-100.0, -600.0), (1500.0, -600.0), (1500.0, 600.0), (-100.0, 600.0)),
                      max_altitude_m=100.0, min_altitude_m=10.0),
    safe_distance_m=20.0, cruise_altitude_m=30.0, speed_m_s=10.0,
)
TOP = SCENE.channel("top")


def traj(points: list[tuple[float, float]], uav: str = "uav1", alt: float = 30.0,
         depart_s: float = 0.0) -> Trajectory:
    wp = np.array([[x, y, alt] for x, y in points])
    return Trajectory(uav, wp, speed_m_s=10.0, depart_s=depart_s)


CLEAN = [(0.0, 0.0), (700.0, 300.0), (1400.0, 0.0)]


def kinds(v: tuple[object, ...]) -> set[str]:
    return {x.kind for x in v}  # type: ignore[attr-defined]


def test_clean_trajectory_passes() -> None:
    assert check_trajectory(SCENE, traj(CLEAN), TOP, []) == ()


@pytest.mark.parametrize(
    ("points", "alt", "kind"),
    [
        ([(0.0, 0.0), (1400.0, 0.0)], 30.0, "threat"),
        ([(0.0, 0.0), (700.0, -300.0), (1400.0, 0.0)], 30.0, "gate"),
        ([(0.0, 0.0), (700.0, 700.0), (1400.0, 0.0)], 30.0, "geofence"),
        (CLEAN, 150.0, "altitude"),
    ],
)
def test_each_violation_kind(points: list[tuple[float, float]], alt: float, kind: str) -> None:
    found = check_trajectory(SCENE, traj(points, alt=alt), TOP, [])
    assert kind in kinds(found)


def test_threat_detail_gives_depth() -> None:
    (v,) = [x for x in check_trajectory(SCENE, traj([(0, 0), (1400, 0)]), None, [])
            if x.kind == "threat"]
    assert "radar" in v.detail and "200.00 m" in v.detail


def test_separation_in_time_not_just_space() -> None:
    mine = traj(CLEAN)
    # Crosses my path at (350, 150), but 100 s after I passed there -> fine.
    later = traj([(350.0, 500.0), (350.0, -100.0)], uav="uav2", depart_s=100.0)
    assert check_trajectory(SCENE, mine, TOP, [later]) == ()
    # The same crossing 3 s after I pass -> conflict.
    soon = traj([(350.0, 500.0), (350.0, -100.0)], uav="uav2", depart_s=3.0)
    assert kinds(check_trajectory(SCENE, mine, TOP, [soon])) == {"separation"}
    # Same path 1 s later: 10 m behind all the way -> violation naming the peer.
    close = traj(CLEAN, uav="uav2", depart_s=1.0)
    (v,) = check_trajectory(SCENE, mine, TOP, [close])
    assert v.kind == "separation" and "uav2" in v.detail
    # Its own previous plan is not a peer.
    assert check_trajectory(SCENE, mine, TOP, [traj(CLEAN)]) == ()


def test_min_separation_symmetric_and_matches_sampling() -> None:
    a = traj(CLEAN)
    b = traj([(1400.0, 50.0), (700.0, 320.0), (0.0, 50.0)], uav="uav2", depart_s=3.0)
    d_ab, t_ab = min_separation(a, b)
    d_ba, t_ba = min_separation(b, a)
    assert d_ab == pytest.approx(d_ba) and t_ab == pytest.approx(t_ba)
    ts = np.linspace(0.0, 200.0, 200001)
    sampled = min(np.linalg.norm(a.position_at(t) - b.position_at(t)) for t in ts[::50])
    assert d_ab <= sampled + 1e-9
    np.testing.assert_allclose(np.linalg.norm(a.position_at(t_ab) - b.position_at(t_ab)), d_ab,
                               atol=1e-6)


def test_a_peer_limited_in_time_counts_only_while_it_exists() -> None:
    """``until_s``: the crossing at ~38 s counts only if the peer still exists then."""
    mine = traj(CLEAN)
    path = [(350.0, 500.0), (350.0, -100.0)]
    soon = traj(path, uav="uav2", depart_s=3.0)
    d_all, t_all = min_separation(mine, soon)
    assert d_all < 20.0 and 30.0 < t_all < 45.0
    gone = Trajectory("uav2", soon.waypoints, speed_m_s=10.0, depart_s=3.0, until_s=30.0)
    assert check_trajectory(SCENE, mine, TOP, [gone]) == ()
    d_gone, t_gone = min_separation(mine, gone)
    assert d_gone >= 20.0 and t_gone <= 30.0
    # Symmetric: the limit of either side bounds the window.
    assert min_separation(gone, mine) == pytest.approx((d_gone, t_gone))
    still = Trajectory("uav2", soon.waypoints, speed_m_s=10.0, depart_s=3.0, until_s=t_all + 1)
    assert kinds(check_trajectory(SCENE, mine, TOP, [still])) == {"separation"}
    with pytest.raises(ValueError, match="until_s"):
        Trajectory("uav2", soon.waypoints, speed_m_s=10.0, until_s=float("nan"))
