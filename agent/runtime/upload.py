"""From the own committed plan to the autopilot: the safety gate, then the upload.

Nothing reaches the vehicle that the gate (:mod:`agent.autopilot.safety_gate`) did not pass:
the whole trajectory, and what the vehicle will fly of it, against the same obstacles the plan
was made against. In flight the vehicle flies the new item 0 at once.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

import numpy as np

from agent.autopilot.safety_gate import ApprovedMission, UploadLimits, check_mission
from agent.errors import VehicleError
from agent.mission.config import Mission
from agent.protocol.epoch import PlanningRound
from agent.protocol.round import channel_constraint
from agent.runtime.clock import PlanClocks
from agent.runtime.events import EventLog
from agent.runtime.link import SwarmLink
from agent.runtime.ownship import Ownship
from agent.runtime.planning import OwnPlanner, ReplanSignal
from agent.runtime.traffic import LEAD_S
from agent.swarm.messages import Status
from planners.planning import merge_short_legs
from planners.scene import Channel, Trajectory

__all__ = ["Uploader", "from_just_ahead"]

log = logging.getLogger("agent.runtime.upload")

_REFUSED_RETRY_S = 0.5
"""Pause after the safety gate refused a plan, before planning again [s, wall]."""


FIRST_ITEM_M = 35.0
"""An in-flight mission's first item lies at least this far along the plan ahead of where the
vehicle is [m]. PX4 flies through a waypoint only within its acceptance radius; one much
closer than its turn radius (v^2 / a: 33 m at 10 m/s) and off the heading it cannot hit, and it
orbits it slowing down: on the PX4-faithful sitl an item 12 m ahead and 25 degrees off took a
vehicle from 9.2 to 0.3 m/s (20 m off its plan, and within d_s of a peer)."""


def from_just_ahead(traj: Trajectory, lead_s: float, at_s: float | None = None) -> Trajectory:
    """``traj`` from where it will be ``lead_s`` after ``at_s`` (default: the departure), and
    at least :data:`FIRST_ITEM_M` along it: the in-flight mission.

    Its first item lies ahead on the plan, so a vehicle that is at (or slightly past) the
    plan's start flies on instead of turning back. Only the head changes; the schedule is the
    plan's. (Starting at the second waypoint instead made the check treat the UAV as waiting
    there until the plan reached it, a phantom conflict.) A plan shorter than that is flown
    whole.
    """
    t0 = traj.depart_s if at_s is None else max(at_s, traj.depart_s)
    pts, ts = traj.timed()
    along = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
    s0 = float(np.interp(t0, ts, along))
    if along[-1] - s0 <= FIRST_ITEM_M:
        return traj if at_s is None else traj.clip_from(t0)
    t_far = float(np.interp(s0 + FIRST_ITEM_M, along, ts))
    return traj.clip_from(max(t0 + lead_s, t_far))


class Uploader:
    """Gates and uploads the own plan of a round; counts the missions uploaded."""

    def __init__(self, uav: str, mission: Mission, link: SwarmLink, clocks: PlanClocks,
                 ownship: Ownship, planner: OwnPlanner, events: EventLog, replan: ReplanSignal,
                 set_status: Callable[[Status], None]) -> None:
        self.me = uav
        self.mission = mission
        self.link = link
        self.clocks = clocks
        self.ownship = ownship
        self.planner = planner
        self.events = events
        self.replan = replan
        self._set_status = set_status
        self.missions_uploaded = 0

    def _gate(self, traj: Trajectory, cruising: bool, channel: Channel | None,
              obstacles: list[Trajectory], from_s: float, limits: UploadLimits,
              home_amsl_m: float | None) -> tuple[list[str], ApprovedMission | None]:
        """The safety gate on ``traj`` and on what the vehicle will fly of it."""
        flown = from_just_ahead(traj, LEAD_S) if cruising else traj
        late_s = self.clocks.plan_now() - traj.depart_s
        if cruising and late_s > LEAD_S:
            # Planning (or a failed upload) took longer than the plan's lead: its start is
            # behind the vehicle now. Fly it from where it is due next, on its own schedule,
            # instead of turning back to the start (seen on a CPU-starved 2-core run).
            flown = from_just_ahead(traj, LEAD_S, at_s=traj.depart_s + late_s)
        findings: list[str] = []
        approved = None
        for candidate in (traj, flown) if flown is not traj else (traj,):
            gate = check_mission(
                self.mission.scene, candidate, channel if candidate is traj else None, obstacles,
                self.mission.origin, home_amsl_m=home_amsl_m,
                limits=limits, separation_from_s=max(from_s, candidate.depart_s)
                if candidate is not traj else from_s,
            )
            findings += [str(f) for f in gate.findings]
            if gate.passed:
                approved = gate.approved()
        return findings, approved

    async def upload(self, rnd: PlanningRound) -> bool:
        """Gate and upload the own latest plan of ``rnd``; True when the vehicle has it."""
        vehicle, traj = self.ownship.vehicle, self.planner.own
        assert vehicle is not None and traj is not None and rnd.own is not None
        if traj.length_m < 1e-6 and self.planner.arrived:
            return True  # parked at the target: nothing to fly
        if self.link.duplicated(self.me) or any(self.link.duplicated(u) for u in rnd.members):
            self.events.emit("mission_rejected", epoch=rnd.epoch, uav=self.me,
                             reason="duplicate uav id: planned with an agent claiming it")
            await asyncio.sleep(_REFUSED_RETRY_S)
            return False
        start = (float(traj.waypoints[0, 0]), float(traj.waypoints[0, 1]))
        channel = channel_constraint(self.mission, self.mission.scene.channel(rnd.own.channel),
                                     start)
        home = vehicle.state.home
        limits = UploadLimits(max_speed_m_s=self.mission.agent.vehicle_max_speed_m_s,
                              acceptance_radius_m=self.mission.agent.acceptance_radius_m)
        from_s = self.planner.check_from(traj.depart_s)
        obstacles = self.planner.gate_obstacles(rnd, from_s)
        # The whole trajectory is checked; what is flown leaves out its start, where the
        # vehicle is already (in flight it may be a little past it, and turning back to it
        # would stop the vehicle in front of its followers). Separation counts from when the
        # check starts (``from_s``: the own departure, or now), and for what is flown from its
        # first item's time: until then the vehicle flies the plan's first leg, which the
        # whole trajectory's check covers (a phantom hold at the first item refused every
        # plan of a UAV following another closer than d_s plus the lead).
        cruising = self.ownship.cruising()
        # Waypoints bunched just before the target (the snap can leave them) make the vehicle
        # pass them all at speed and stop a braking distance past its target, towards a
        # neighbour's slot: the plan is flown without them when the gate passes that too.
        p = self.mission.planner
        lean = merge_short_legs(traj, p.min_leg_m, p.min_final_leg_m)
        findings: list[str] = []
        approved = None
        for base in (lean, traj) if lean is not traj else (traj,):
            findings, approved = self._gate(base, cruising, channel, obstacles, from_s, limits,
                                            home.alt if home is not None else None)
            if approved is not None and not findings:
                break
        if findings or approved is None:
            reason = "; ".join(findings)
            log.error("%s: safety gate refused epoch %d plan: %s", self.me, rnd.epoch, reason)
            self.events.emit("mission_rejected", epoch=rnd.epoch, uav=self.me, reason=reason)
            self.replan.force("refused", wake=False)  # plan again against what is known now
            await asyncio.sleep(_REFUSED_RETRY_S)
            return False
        try:
            if vehicle.state.in_air:
                report = await vehicle.replace_mission_in_flight(approved, verify_s=0.5)
            else:
                report = await vehicle.upload(approved)
                await vehicle.arm_and_start()
        except VehicleError as exc:
            log.warning("%s: upload failed: %s", self.me, exc)
            self.events.emit("mission_rejected", epoch=rnd.epoch, uav=self.me, reason=str(exc))
            # The vehicle flew its old mission meanwhile (a timed-out upload lasts seconds):
            # the plan's start is behind it now. Plan afresh from where it is, so that the
            # retry neither turns back nor cuts across to the stale plan (16.9 m seen).
            self.replan.force("upload_failed", wake=False)
            await asyncio.sleep(0.2)
            return False
        self.missions_uploaded += 1
        self.planner.arrived = False
        self._set_status(Status.FLYING)
        self.events.emit("mission_accepted", epoch=rnd.epoch, uav=self.me,
                         revision=rnd.own.revision, upload_s=round(report.duration_s, 4),
                         missions_uploaded=self.missions_uploaded)
        return True
