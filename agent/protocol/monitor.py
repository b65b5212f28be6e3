"""The last-resort conflict monitor: from the peers' live States, who must brake now.

Plans are proven separated; this watches what the vehicles actually do, for when the proof's
inputs are wrong (a plan built on stale commits, a vehicle far off its plan, a peer whose agent
died mid-replan). Every agent runs it on every State it receives: both vehicles are
extrapolated in straight lines from their latest position and velocity, and when they would
come within d_s inside the reaction time the *lower-priority* of the two holds (brakes into
PX4 HOLD) at once. Both agents judge the same pair by the same rule, so exactly one of them
acts, without a message.

The argument (what is assumed):

* States arrive at ``state_rate_hz`` with a network delay of at most ``delay_s``: a peer's
  position is at most ``1 / state_rate_hz + delay_s`` old, and is moved forward by its
  velocity over that age;
* a vehicle told to hold stops within ``brake_s`` (PX4: command latency about 0.3 s, then
  MPC_ACC_HOR 3 m/s^2: 10 m/s stops in 3.3 s more) and travels at most
  ``v (latency + v / (2 a))`` meanwhile;
* so the horizon is ``age + brake_s``: an approach predicted within it is met while the vehicle
  can still stop short of it, if the other flies straight. A peer that turns into it is
  judged again at its next State (0.2 s later at 5 Hz).

Pure: States in, decisions out.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from agent.swarm.keys import id_order_key
from agent.swarm.messages import Vec3

__all__ = [
    "Conflict",
    "Reach",
    "approach_if_braking",
    "closest_approach",
    "conflicts",
    "must_hold",
    "reaction_horizon_s",
]


@dataclass(frozen=True)
class Reach:
    """One vehicle as the monitor sees it: where, how fast, and how old that is."""

    uav: str
    position_enu: Vec3
    velocity_enu: Vec3
    age_s: float = 0.0
    """How old the position is [s] (the State's age, or the own sample's)."""
    holding: bool = False
    """It holds already (it is a fixed obstacle)."""

    def now(self) -> tuple[float, float, float]:
        """Where it is now, moved forward over its age by its velocity."""
        p, v, a = self.position_enu, self.velocity_enu, self.age_s
        return (p[0] + v[0] * a, p[1] + v[1] * a, p[2] + v[2] * a)


@dataclass(frozen=True)
class Conflict:
    """A predicted approach within d_s: with whom, how close, in how long."""

    uav: str
    distance_m: float
    in_s: float


def reaction_horizon_s(state_rate_hz: float, delay_s: float, speed_m_s: float,
                       accel_m_s2: float = 3.0, latency_s: float = 0.3) -> float:
    """How far ahead the monitor looks [s]: the States' age, the hold command's latency and the
    braking from ``speed_m_s`` at ``accel_m_s2`` (module docs)."""
    return 1.0 / state_rate_hz + delay_s + latency_s + speed_m_s / accel_m_s2


def closest_approach(a: Reach, b: Reach, horizon_s: float) -> tuple[float, float]:
    """The smallest distance [m] between ``a`` and ``b`` flying straight on within
    ``horizon_s`` from now, and when [s from now]."""
    pa, pb = a.now(), b.now()
    va = (0.0, 0.0, 0.0) if a.holding else a.velocity_enu
    vb = (0.0, 0.0, 0.0) if b.holding else b.velocity_enu
    r = [pb[k] - pa[k] for k in range(3)]
    w = [vb[k] - va[k] for k in range(3)]
    ww = sum(x * x for x in w)
    t = 0.0 if ww < 1e-12 else min(max(-sum(r[k] * w[k] for k in range(3)) / ww, 0.0),
                                   horizon_s)
    d = math.sqrt(sum((r[k] + w[k] * t) ** 2 for k in range(3)))
    return d, t


def approach_if_braking(me: Reach, peer: Reach, react_s: float, accel_m_s2: float,
                        horizon_s: float, step_s: float = 0.1) -> tuple[float, float]:
    """The smallest distance [m] between ``me`` flying on for ``react_s`` and then braking to
    a stop at ``accel_m_s2``, and ``peer`` flying straight on (or standing, if it holds),
    within ``horizon_s`` from now, and when [s from now].

    What a hold decided *now* can still avoid: a follower closing slowly on a leader brakes
    long before the gap closes, so it need not hold; flown straight on at full speed to the
    horizon (``closest_approach``) it would, which held followers behind a leader that only
    turned (real PX4, paper-4uav: predicted 19 m at the horizon, flown 31 m).
    """
    pa, pb = me.now(), peer.now()
    va = (0.0, 0.0, 0.0) if me.holding else me.velocity_enu
    vb = (0.0, 0.0, 0.0) if peer.holding else peer.velocity_enu
    speed = math.sqrt(va[0] ** 2 + va[1] ** 2 + va[2] ** 2)
    stop_s = speed / accel_m_s2 if accel_m_s2 > 0.0 else math.inf
    unit = tuple(v / speed for v in va) if speed > 1e-9 else (0.0, 0.0, 0.0)
    best, when = math.inf, 0.0
    n = max(1, math.ceil(horizon_s / step_s))
    for i in range(n + 1):
        t = horizon_s * i / n
        tau = min(max(t - react_s, 0.0), stop_s)  # braking time so far
        flown = speed * min(t, react_s) + speed * tau - 0.5 * accel_m_s2 * tau * tau
        d = math.sqrt(sum((pa[k] + unit[k] * flown - pb[k] - vb[k] * t) ** 2 for k in range(3)))
        if d < best:
            best, when = d, t
    return best, when


def must_hold(me: Reach, peers: Iterable[Reach], safe_distance_m: float,
              horizon_s: float) -> Conflict | None:
    """The conflict for which this vehicle (``me``) must hold now, or None.

    A pair predicted within d_s inside the horizon: the lower-priority of the two holds (the
    natural id order, as in planning); a peer that holds already is a fixed obstacle, from
    which this vehicle holds whatever its priority. A vehicle that holds itself does nothing
    more."""
    if me.holding:
        return None
    worst: Conflict | None = None
    for peer in peers:
        if peer.uav == me.uav:
            continue
        d, t = closest_approach(me, peer, horizon_s)
        if d >= safe_distance_m:
            continue
        lower = peer.holding or id_order_key(me.uav) > id_order_key(peer.uav)
        if lower and (worst is None or d < worst.distance_m):
            worst = Conflict(peer.uav, d, t)
    return worst


def conflicts(reaches: Sequence[Reach], safe_distance_m: float,
              horizon_s: float) -> list[tuple[str, Conflict]]:
    """For every vehicle of ``reaches``, its :func:`must_hold` decision against the others
    (what the whole swarm decides, for tests and the simulator's checks)."""
    out = []
    for me in reaches:
        c = must_hold(me, [r for r in reaches if r.uav != me.uav], safe_distance_m, horizon_s)
        if c is not None:
            out.append((me.uav, c))
    return out
