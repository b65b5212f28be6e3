"""What the swarm link knows of each UAV: a peer's latest State, the own vehicle's report, and
where either will be when a plan takes effect."""

from __future__ import annotations

from dataclasses import dataclass

from agent.swarm.messages import IDLE, MemberSnapshot, State, Vec3

__all__ = ["AIRBORNE_UP_M", "OwnReport", "Peer", "dead_reckoning"]

AIRBORNE_UP_M = 2.0
"""A UAV reporting more than this above the origin is in the air [m]."""


@dataclass
class Peer:
    """A peer's latest State and when it arrived."""

    state: State
    received_s: float
    """Protocol clock when it arrived [s]."""


@dataclass(frozen=True)
class OwnReport:
    """What the own vehicle says, for the own State and the own snapshot."""

    position_enu: Vec3 | None
    """[m]; None before the first position fix."""
    velocity_enu: Vec3 = (0.0, 0.0, 0.0)
    """[m/s]."""
    geodetic: Vec3 | None = None
    """(lat [deg], lon [deg], alt AMSL [m])."""
    battery_fraction: float = 1.0
    vehicle_link_up: bool = True
    airborne: bool = False
    position_age_s: float = 0.0
    """How old the position sample is [s, wall]: a silent link freezes it."""


def dead_reckoning(peer: Peer, now_s: float, ahead_s: float, speedup: float,
                   channel: str) -> MemberSnapshot:
    """Where a peer will be ``ahead_s`` protocol seconds from now, from its latest State.

    An idle peer (waiting, holding, arrived) hovers: its State can be an idle period old, and
    the velocity it carries was the vehicle's at a status change, not since.
    """
    pos, vel = peer.state.position_enu, peer.state.velocity_enu
    if peer.state.status in IDLE:
        vel = (0.0, 0.0, 0.0)
    dt = (ahead_s + now_s - peer.received_s) * speedup
    predicted = (pos[0] + vel[0] * dt, pos[1] + vel[1] * dt, pos[2])
    return MemberSnapshot(peer.state.uav, predicted, vel, pos[2] > AIRBORNE_UP_M, channel)
