"""Tuning knobs of the trajectory planner (Know-PSO, cost, polish), with their units."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["PlannerParams"]


@dataclass(frozen=True)
class PlannerParams:
    """How hard the planner searches, and the Know-PSO coefficients of eqs. (4)-(8)."""

    particles: int = 50
    """Swarm size m_p."""
    iterations: int = 200
    """PSO iterations (IterNum)."""
    waypoints: int = 6
    """Interior waypoints between start and target: the decision variables (2 each)."""
    variant: Literal["know-pso", "pso"] = "know-pso"
    """``"pso"``: eq. (4); ``"know-pso"``: plus worst repulsion (5) and energy (6)-(8)."""
    stall_iterations: int = 30
    """In the second half of the run, stop the swarm when its best improved by less than
    ``stall_tol_m`` over this many iterations (0: always run all ``iterations``)."""
    stall_tol_m: float = 0.5
    """See ``stall_iterations`` [m of cost]."""
    polish: bool = True
    """Refine the best particle by quasi-Newton steps on a smooth penalty after the swarm."""
    inertia_start: float = 0.9
    """omega at the first iteration (decays linearly to ``inertia_end``)."""
    inertia_end: float = 0.4
    """omega at the last iteration."""
    c1: float = 1.5
    """Cognitive coefficient (pull to the personal best)."""
    c2: float = 1.5
    """Social coefficient (pull to the global best)."""
    c3: float = 0.3
    """Repulsion from the personal worst, eq. (5); decays to 0 at ``knowledge_until``."""
    c4: float = 0.3
    """Repulsion from the global worst, eq. (5); decays to 0 at ``knowledge_until``."""
    c5: float = 0.5
    """Energy-transfer gain for bad particles, eq. (8) made unit-correct; decays like c3, c4."""
    knowledge_until: float = 0.5
    """Fraction of the run after which the knowledge terms are off (pure eq. (4) refinement)."""
    good_fraction: float = 0.2
    """m1 / m_p: share of particles counted as good (their energy) and as bad (who get it)."""
    worst_repulsion: bool = True
    """Ablation switch for the c3, c4 terms (only with ``variant="know-pso"``)."""
    energy_transfer: bool = True
    """Ablation switch for the energy term (only with ``variant="know-pso"``)."""
    vmax_fraction: float = 0.1
    """V_max per dimension as a fraction of the search box's extent."""
    init_spread_m: float = 25.0
    """Standard deviation [m] of the initial waypoints around a path through the gate."""
    penalty_weight: float = 50.0
    """Cost per metre of violation (gate miss, threat depth, fence, separation shortfall) [m/m]."""
    threat_margin_m: float = 0.05
    """Planned keep-out is radius + margin, so the exact check passes with room to spare [m]."""
    separation_margin_m: float = 1.0
    """Planned separation is d_s + margin [m]."""
    polish_iterations: int = 25
    """Quasi-Newton steps per penalty level in the polish."""
    polish_reach_m: float = 25.0
    """The polish keeps only peers within separation + this of the swarm's best path [m]."""
    relevance_m: float = 100.0
    """Peers whose trajectory never comes within this of the nominal path are left out of the
    cost (the exact check afterwards still covers all of them) [m]."""
    attempts: int = 3
    """Replans with a fresh seed (and all peers in the cost) before reporting infeasible."""
    min_leg_m: float = 5.0
    """Interior waypoints closer than this to the previous one or to the target are dropped
    (when the result still passes the exact check): a vehicle passes a waypoint within its
    acceptance radius, and one that reaches a bunch of them before the target at speed stops
    only a braking distance past the target [m]."""
    min_final_leg_m: float = 20.0
    """Interior waypoints closer than this to the target are dropped too (when still legal),
    so the vehicle brakes into its target on a straight leg: from cruise speed it needs
    v^2 / (2 a) = 16.7 m at 10 m/s and 3 m/s^2, plus its acceptance radius; a last waypoint
    4 m before the target left a vehicle 12 m past it, 17.9 m from its neighbour's slot [m]."""

    max_wait_s: float = 120.0
    """A UAV that hovers at its start may wait there up to this long for peers to pass first,
    instead of detouring round them (``plan_own``'s ``may_wait``); 0: never waits [s]."""

    route_first: bool = True
    """Try the shortest route through the channel first (:mod:`planners.routes`), with waits
    at the start and in lanes beside it, before any swarm search: exact, and milliseconds."""
    route_turn_deg: float = 15.0
    """Largest turn at a waypoint of a route's arcs (PX4 passes 15 degrees near cruise speed
    with a 10 m acceptance radius) [deg]."""
    lanes: int = 3
    """Lanes beside the shortest route tried before the swarm search (0: only the route)."""
    lane_width_m: float | None = None
    """Distance between lanes [m]; None: d_s + ``separation_margin_m``."""
    wait_step_s: float = 0.5
    """Resolution of the search over the departure delay [s]."""

    corner_accel_m_s2: float = 3.0
    """The vehicle's horizontal acceleration (PX4 MPC_ACC_HOR, the sitl vehicle's): turns
    sharper than the vehicle flies on time cost ``v^2 / a`` metres per radian beyond
    :data:`planners.cornering.MAX_TURN_DEG`; inf: turns cost nothing [m/s^2]."""

    def __post_init__(self) -> None:
        for name in ("particles", "iterations", "waypoints", "attempts"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"planner.{name} must be >= 1, got {getattr(self, name)}")
        if not self.corner_accel_m_s2 > 0.0:
            raise ValueError(f"planner.corner_accel_m_s2 must be > 0, got {self.corner_accel_m_s2}")
        if self.variant not in ("know-pso", "pso"):
            raise ValueError(f"planner.variant must be 'know-pso' or 'pso', got {self.variant!r}")
        if not 0.0 < self.good_fraction <= 0.5:
            raise ValueError(f"planner.good_fraction must be in (0, 0.5], got {self.good_fraction}")
