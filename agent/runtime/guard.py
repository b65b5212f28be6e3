"""The last-resort conflict monitor in flight: a predicted approach within d_s holds a vehicle.

Plans are proven separated (the safety gate checks every upload against the commits it
knows); this guards what the proof cannot see: a plan built on inputs that came too late, a
vehicle far off its plan, a peer whose agent died mid-replan. On every peer State the agent
extrapolates both vehicles (:mod:`agent.protocol.monitor`, whose docstring states what is
assumed about message delay and braking): when they would come within d_s inside the reaction
horizon and this UAV is the lower-priority one (a peer that holds is a fixed obstacle to it),
the vehicle brakes into PX4 HOLD at once, tells the swarm (State ``holding``), logs a
``conflict_hold`` event and plans again from the hover. The horizon is counted on the
mission clock: the States' period, their delay and the hold command's latency are wall
times, ``speedup`` times longer there in ``sim``.
"""

from __future__ import annotations

from dataclasses import dataclass

from agent.protocol.monitor import (
    Conflict,
    Reach,
    approach_if_braking,
    must_hold,
    reaction_horizon_s,
)
from agent.swarm.keys import id_order_key
from agent.swarm.messages import State, Status

__all__ = ["AIRBORNE", "DELAY_S", "Guard"]

DELAY_S = 0.1
"""Assumed worst delay of a State on the swarm link [s, wall] (loopback and LAN: well under)."""
LATENCY_S = 0.3
"""From the hold command to PX4 braking [s, wall] (DO_SET_MODE answered within about 0.3 s)."""
AIRBORNE = frozenset({Status.FLYING, Status.HOLDING, Status.ARRIVED})
"""Peers the monitor judges: in the air at cruise altitude (a holding or arrived one stands)."""


@dataclass(frozen=True)
class Guard:
    """The monitor's parameters for one mission; :meth:`check` is pure."""

    safe_distance_m: float
    state_rate_hz: float
    speed_m_s: float
    speedup: float = 1.0
    accel_m_s2: float = 3.0

    @property
    def horizon_s(self) -> float:
        """How far ahead it looks [s, mission clock]."""
        k = self.speedup
        return reaction_horizon_s(self.state_rate_hz / k, DELAY_S * k, self.speed_m_s,
                                  self.accel_m_s2, latency_s=LATENCY_S * k)

    @property
    def react_s(self) -> float:
        """How long the vehicle flies on before a hold decided at the next State would start
        braking [s, mission clock]: a State period, its delay, the command's latency."""
        k = self.speedup
        return k * (1.0 / self.state_rate_hz + DELAY_S + LATENCY_S)

    def check(self, me: Reach, peer: State) -> Conflict | None:
        """The conflict for which this (flying) vehicle must hold now because of ``peer``.

        Only the lower-priority UAV of a pair holds (a holding or arrived peer stands still for
        it), when the pair is predicted within d_s inside the horizon (``must_hold``) and would
        still come within d_s if this vehicle waited for the next State before braking: what
        only a hold now avoids (``approach_if_braking``)."""
        if peer.status not in AIRBORNE or not peer.vehicle_link_up:
            return None
        if id_order_key(me.uav) < id_order_key(peer.uav):
            # the higher-priority UAV flies on: its planner keeps clear of a lower one that
            # hovers off its plan (Traffic.hovering_off_plan). Holding it for a held lower one
            # made both hold and replan in turn, each across the other's hover (11 m, d_s 20,
            # a freeze/thaw flight on a loaded machine).
            return None
        other = Reach(peer.uav, peer.position_enu, peer.velocity_enu,
                      holding=peer.status is not Status.FLYING)
        conflict = must_hold(me, [other], self.safe_distance_m, self.horizon_s)
        if conflict is None:
            return None
        d, t = approach_if_braking(me, other, self.react_s, self.accel_m_s2, self.horizon_s)
        return Conflict(peer.uav, d, t) if d < self.safe_distance_m else None
