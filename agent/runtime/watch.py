"""Watching the own flight: airborne, target reached, vehicle link, deviation from the plan.

Deviation: off or behind its own plan by more than ``agent.deviation_margin_m``, the agent
replans from where it will be and commits a new revision; lower-priority members whose plans
now conflict replan in turn (prioritised planning). A position sample is judged against where
the plan was when the sample was taken, so a frozen sample (a silent link) is no deviation.

Vehicle link loss: the vehicle flies on with its last mission; the agent says so in its State
(``vehicle_link_up`` false), plans and uploads nothing until the link is back (its position is
stale and no upload could land), and the peers keep its last commit as its trajectory. Once the
link returns it plans afresh from where the vehicle really is.

Waypoint altitude acceptance: once airborne the agent widens PX4's NAV_MC_ALT_RAD from 0.8 m to
:data:`CRUISE_ALT_ACCEPT_M`. PX4 keeps re-estimating its home altitude in flight (SIH: 2.2 m of
wander in one flight, updates every few seconds) and moves every item's absolute altitude with it
(``updateMissionAltAfterHomeChanged``), so a vehicle flying level lags its item by up to 1.7 m
vertically while it crosses the 2 m horizontal radius in 0.4 s at 10 m/s. An item missed that
way is not accepted: PX4 overshoots it, brakes, turns back to it (on real PX4: an in-flight
upload's first item passed 0.3 m away but 1.07 m low cost 13 s standing and three deviation
replans). The take-off is left at PX4's default, as recorded and predicted
(``planners.flight_takeoff``); every cruise waypoint lies at one altitude.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable

import numpy as np

from agent.autopilot.vehicle import Vehicle
from agent.errors import VehicleError
from agent.mission.config import Mission
from agent.protocol.round import RoundDecision, reach_after
from agent.runtime.clock import PlanClocks
from agent.runtime.events import EventLog
from agent.runtime.hold import DepartureHold
from agent.runtime.link import SwarmLink
from agent.runtime.memory import release_free_memory
from agent.runtime.ownship import ALT_TOLERANCE_M, Ownship
from agent.runtime.pacer import Pacer
from agent.runtime.planning import ARRIVED_M, OwnPlanner, ReplanSignal
from agent.swarm.messages import Status

__all__ = ["FlightWatch"]

log = logging.getLogger("agent.runtime.watch")

_WATCH_PERIOD_S = 0.2
_DEVIATION_COOLDOWN_S = 3.0
"""Shortest time between two deviation replans [s, protocol clock]."""
_POSITION_STALE_S = 1.0
"""A position sample older than this says nothing about deviation [s, wall] (PX4 sends 50 Hz)."""
CRUISE_ALT_ACCEPT_M = 3.0
"""NAV_MC_ALT_RAD in flight: vertical acceptance of the cruise waypoints [m] (module docs)."""
_TRIM_PERIOD_S = 30.0
"""How often the heaps' free pages go back to the OS in flight (:mod:`agent.runtime.memory`)."""


class FlightWatch:
    """``run(vehicle)`` until cancelled, from the launch on."""

    def __init__(self, uav: str, mission: Mission, link: SwarmLink, clocks: PlanClocks,
                 ownship: Ownship, planner: OwnPlanner, hold: DepartureHold, events: EventLog,
                 replan: ReplanSignal, decision: Callable[[], RoundDecision | None],
                 set_status: Callable[[Status], None]) -> None:
        self.me = uav
        self.mission = mission
        self.link = link
        self.clocks = clocks
        self.ownship = ownship
        self.planner = planner
        self.hold = hold
        self.events = events
        self.replan = replan
        self._decision = decision
        self._set_status = set_status
        self._last_deviation_s = -math.inf
        self.pacer = Pacer.of(mission.scene.flight, mission.agent.vehicle_max_speed_m_s)
        self._pacing: asyncio.Task[None] | None = None
        self._accepting: asyncio.Task[None] | None = None

    async def run(self, vehicle: Vehicle) -> None:
        """Watch progress: target reached, deviation from the plan, vehicle link."""
        link_up = True
        airborne = False
        cruise_m = self.mission.scene.cruise_altitude_m - ALT_TOLERANCE_M
        trimmed_s = time.monotonic()
        while True:
            await asyncio.sleep(_WATCH_PERIOD_S)
            if time.monotonic() - trimmed_s >= _TRIM_PERIOD_S:
                trimmed_s = time.monotonic()
                release_free_memory()  # the planning rounds' arrays, freed but kept by malloc
            vs = vehicle.state
            if not airborne and vs.in_air and vs.relative_altitude_m >= cruise_m:
                airborne = True
                self.events.emit("airborne")
                self._accepting = asyncio.get_running_loop().create_task(
                    self._widen_alt_accept(vehicle), name="alt-accept")
            if vs.link_ok != link_up:
                link_up = vs.link_ok
                self.events.emit("vehicle_link", up=link_up)
                self.link.publish_state_now()  # the peers hear of it now, not at the next idle
            pos = self.ownship.enu(vs)
            decision, own = self._decision(), self.planner.own
            if pos is None or decision is None or own is None:
                continue
            target = decision.targets.get(self.me)
            if (target is not None and not self.planner.arrived
                    and math.dist(pos[:2], target) <= ARRIVED_M
                    and reach_after(own, self.clocks.plan_now(), target)
                    <= self.mission.agent.deviation_margin_m):
                self.planner.arrived = True
                self._set_status(Status.ARRIVED)
                self.events.emit("target_reached", uav=self.me, epoch=decision.epoch)
            # not on a stale position while the link is down
            if (airborne and link_up and vs.relative_altitude_m >= cruise_m
                    and not self.check_deviation(pos)):
                self._pace(vehicle, pos, vs.mission_current)

    async def _widen_alt_accept(self, vehicle: Vehicle) -> None:
        """NAV_MC_ALT_RAD = :data:`CRUISE_ALT_ACCEPT_M` once airborne (module docs)."""
        try:
            await vehicle.set_param("NAV_MC_ALT_RAD", CRUISE_ALT_ACCEPT_M)
        except VehicleError as e:
            log.warning("%s: NAV_MC_ALT_RAD not set (%s): PX4 may miss a waypoint flown "
                        "level while its home altitude wanders", self.me, e)

    def _pace(self, vehicle: Vehicle, pos: tuple[float, float, float], passed: int) -> None:
        """Keep the plan's clock with a speed command (:mod:`agent.runtime.pacer`)."""
        own = self.planner.own
        if (own is None or self.planner.arrived or self.hold.departing()
                or (self._pacing is not None and not self._pacing.done())
                or not self.ownship.telemetry_trusted()):
            return
        speed = self.pacer.command(own, (pos[0], pos[1]), self.clocks.plan_now(), passed)
        if speed is None:
            return

        async def command() -> None:
            try:
                await vehicle.set_speed(speed, timeout_s=2.0)
            except VehicleError as e:
                log.warning("%s: speed command %.1f m/s failed: %s", self.me, speed, e)

        self._pacing = asyncio.get_running_loop().create_task(command(), name="pace")

    def check_deviation(self, pos: tuple[float, float, float]) -> bool:
        """Replan when the vehicle is further from where its plan is than the margin; True
        when it does."""
        own = self.planner.own
        if self.planner.arrived or own is None or not self.ownship.telemetry_trusted() \
                or self.hold.departing():
            return False  # (a departure hold keeps the vehicle at its start on purpose)
        now = self.clocks.proto_now()
        if now - self._last_deviation_s < _DEVIATION_COOLDOWN_S:
            return False
        # Judge the sample against where the plan was when it was taken: a link that went
        # silent (not yet noticed) freezes the position, which is not a deviation.
        age_s = self.ownship.position_age_s() if self.ownship.vehicle is not None else 0.0
        if age_s > _POSITION_STALE_S:
            return False
        t = self.clocks.plan_now() - age_s * self.clocks.speedup
        if t < own.depart_s:
            return False
        expected = own.position_at(t)
        error_m = float(np.hypot(pos[0] - expected[0], pos[1] - expected[1]))
        if error_m > self.mission.agent.deviation_margin_m:
            self._last_deviation_s = now
            log.info("%s: %.1f m off plan: replanning", self.me, error_m)
            self.events.emit("deviation", uav=self.me, error_m=round(error_m, 2))
            self.replan.force("deviation")
            return True
        return False
