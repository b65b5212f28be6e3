"""The vehicle's flight logic as a pure state machine: ``step(state, dt) -> state`` and commands.

This is PX4's commander + navigator reduced to what the agent relies on (all measured on PX4 SITL,
``px4-reference/summary.md``):

- MISSION on the ground, armed: after the spool-up and take-off ramp, climb vertically to the
  current item's altitude (at least MIS_TAKEOFF_ALT), slowly (MPC_TKO_SPEED) below
  MPC_LAND_ALT1; then fly the items; the next item becomes current inside the acceptance radius.
- The cruise speed is MPC_XY_CRUISE when a mission starts (PX4 resets it on activation and
  replays the last DO_CHANGE_SPEED item it has run); a DO_CHANGE_SPEED item takes effect when
  the navigator reaches it, i.e. MAVSDK's item speed only after its waypoint is reached.
- A mission loaded while flying in MISSION mode is flown from its first item at once.
- End of mission: LOITER (MAVSDK's HOLD) at the last waypoint, still armed.
- LOITER during a mission pauses it; MISSION again resumes towards the same item.
- RTL: climb to RTL_RETURN_ALT (30 m) unless higher, return, descend, disarm 2 s after touchdown.
- Armed on the ground without taking off: disarm after COM_DISARM_PRFLT (10 s).

How the vehicle flies between items is PX4's setpoint chain (``sitl.kinematics``) with the
shared :class:`planners.flight_model.FlightModel`. Commands return ``(new_state, result)`` with
MAV_RESULT codes; nothing here does I/O.
"""

from __future__ import annotations

import math
from dataclasses import replace

from sitl.kinematics import Body, Disturbance, Setpoint, reset_autopilot, step_body
from sitl.mission import PlanItem, StepKind
from sitl.modes import FlightMode, LandedState

__all__ = [
    "FlightConfig",
    "FlightState",
    "Phase",
    "Result",
    "arm",
    "change_speed",
    "disarm",
    "load_mission",
    "place",
    "reposition",
    "set_battery",
    "set_current",
    "set_disturbance",
    "set_gps",
    "set_mode",
    "step",
    "takeoff",
]

from sitl.flight_state import FlightConfig, FlightState, Phase, Point3, Result

# ---------------------------------------------------------------- helpers


def _pos(s: FlightState) -> Point3:
    b = s.body
    return (b.east_m, b.north_m, b.up_m)


def _braking_point(s: FlightState) -> Point3:
    """Where the vehicle stops when it brakes now: PX4's hold point (TrajMath
    ``computeBrakingDistanceFromVelocity``: v^2 / (2a) after a jerk delay of a / j)."""
    b = s.body
    m = s.config.model
    v = b.ground_speed_m_s
    k = v / (2.0 * m.accel_m_s2) + m.accel_m_s2 / m.jerk_m_s3  # distance / speed [s]
    return (b.east_m + b.v_east_m_s * k, b.north_m + b.v_north_m_s * k, b.up_m)


def _descent_cap(s: FlightState) -> float:
    c = s.config
    up = s.body.up_m
    fast = c.model.descent_m_s
    if up >= c.land_alt1_m:
        return fast
    if up <= c.land_alt2_m:
        return c.land_speed_m_s
    frac = (up - c.land_alt2_m) / (c.land_alt1_m - c.land_alt2_m)
    return c.land_speed_m_s + frac * (fast - c.land_speed_m_s)


def _skip_do(s: FlightState, seq: int, speed_m_s: float | None = None,
             ) -> tuple[int, float, float]:
    """First navigation item at or after ``seq``, the cruise speed after the DO items (from
    ``speed_m_s``, default the current one) and the last DO_CHANGE_SPEED item's speed among
    them (else ``s.mission_speed_m_s``)."""
    speed = s.speed_m_s if speed_m_s is None else speed_m_s
    item_speed = s.mission_speed_m_s
    while seq < len(s.plan) and not s.plan[seq].kind.is_nav:
        item = s.plan[seq]
        if item.kind is StepKind.SPEED and math.isfinite(item.speed_m_s) and item.speed_m_s > 0:
            speed = item_speed = min(item.speed_m_s, s.config.model.max_speed_m_s)
        seq += 1
    return seq, speed, item_speed


def _item_target(s: FlightState, item: PlanItem) -> Point3:
    e = item.east_m if math.isfinite(item.east_m) else s.body.east_m
    n = item.north_m if math.isfinite(item.north_m) else s.body.north_m
    u = item.up_m if math.isfinite(item.up_m) else s.body.up_m
    return (e, n, u)


def _mission_phase(s: FlightState) -> Phase:
    """Where a (re)started mission begins: the take-off climb unless already flying."""
    return Phase.CLIMB if s.landed in (LandedState.ON_GROUND, LandedState.TAKEOFF) else Phase.FLY


def _climb_at(s: FlightState) -> float:
    """When a take-off commanded now starts to climb: PX4 spools the motors up for
    COM_SPOOLUP_TIME after arming, then ramps the take-off thrust (MPC_TKO_RAMP_T); the model's
    ``takeoff_delay_s`` is the whole wait when both start together (arm, then start)."""
    delay = s.config.model.takeoff_delay_s
    spool = min(1.0, delay)
    return max(s.t_s + delay - spool, s.armed_at_s + delay)





def _hover(s: FlightState, mode: FlightMode = FlightMode.LOITER) -> FlightState:
    target = _braking_point(s) if s.in_air else _pos(s)
    return replace(s, mode=mode, target=target, phase=Phase.IDLE)


# ---------------------------------------------------------------- commands


def arm(s: FlightState, force: bool = False) -> tuple[FlightState, Result]:
    """COMPONENT_ARM_DISARM(1): refused while the pre-arm checks fail, unless forced."""
    if s.armed:
        return s, Result.ACCEPTED
    if not force and not s.prearm_ok:
        return s, Result.TEMPORARILY_REJECTED
    pos = _pos(s)
    return (
        replace(s, armed=True, armed_at_s=s.t_s, landed_at_s=None, home=(pos[0], pos[1], 0.0),
                target=pos if s.mode is FlightMode.LOITER else s.target),
        Result.ACCEPTED,
    )


def disarm(s: FlightState, force: bool = False) -> tuple[FlightState, Result]:
    """COMPONENT_ARM_DISARM(0): refused in the air unless forced (then it falls)."""
    if not s.armed:
        return s, Result.ACCEPTED
    if s.in_air and not force:
        return s, Result.TEMPORARILY_REJECTED
    return replace(s, armed=False), Result.ACCEPTED


def set_mode(s: FlightState, mode: FlightMode) -> tuple[FlightState, Result]:
    """DO_SET_MODE to a PX4 AUTO sub-mode; what MAVSDK's start/pause/hold/RTL send."""
    if mode is FlightMode.LOITER:
        return _hover(s), Result.ACCEPTED
    if mode is FlightMode.MISSION:
        if not s.plan:
            # PX4 enters MISSION and fails its pre-arm checks on the ground; loiters in the air.
            return (_hover(s, FlightMode.MISSION) if not s.in_air else _hover(s)), Result.ACCEPTED
        if s.complete:
            return (s if s.mode is FlightMode.LOITER else _hover(s)), Result.ACCEPTED
        # PX4 resets the cruise speed on activation and replays the last speed item it ran
        resume = s.mission_speed_m_s if math.isfinite(s.mission_speed_m_s) else (
            s.config.cruise_speed_m_s)
        seq, speed, item_speed = _skip_do(s, s.current_seq, resume)
        climbing = _mission_phase(s) is Phase.CLIMB
        return (
            replace(s, mode=FlightMode.MISSION, started=True, started_at_s=s.t_s,
                    current_seq=seq, speed_m_s=speed,
                    mission_speed_m_s=item_speed, phase=_mission_phase(s),
                    leg_from=_pos(s), climb_at_s=_climb_at(s) if climbing and (
                        s.phase is not Phase.CLIMB) else s.climb_at_s),
            Result.ACCEPTED,
        )
    if mode is FlightMode.RTL:
        before = s.mode if s.mode in (FlightMode.MISSION, FlightMode.LOITER) else FlightMode.LOITER
        rtl_up = max(s.body.up_m, s.home[2] + s.config.rtl_alt_m)
        return (
            replace(s, mode=FlightMode.RTL, mode_before_rtl=before, phase=Phase.CLIMB,
                    target=(s.body.east_m, s.body.north_m, rtl_up)),
            Result.ACCEPTED,
        )
    if mode is FlightMode.TAKEOFF:
        return takeoff(s, None)
    return (
        replace(s, mode=FlightMode.LAND, phase=Phase.DESCEND,
                target=(s.body.east_m, s.body.north_m, 0.0)),
        Result.ACCEPTED,
    )


def takeoff(s: FlightState, up_m: float | None) -> tuple[FlightState, Result]:
    """NAV_TAKEOFF: AUTO/TAKEOFF to ``up_m`` (default MIS_TAKEOFF_ALT), even when disarmed."""
    if not s.gps_ok:
        return s, Result.TEMPORARILY_REJECTED
    alt = up_m if up_m is not None and math.isfinite(up_m) else s.home[2] + s.config.takeoff_alt_m
    return (
        replace(s, mode=FlightMode.TAKEOFF, phase=Phase.CLIMB,
                target=(s.body.east_m, s.body.north_m, max(alt, s.body.up_m)),
                climb_at_s=_climb_at(s) if not s.in_air else s.t_s),
        Result.ACCEPTED,
    )


def reposition(s: FlightState, target: Point3, speed_m_s: float) -> tuple[FlightState, Result]:
    """DO_REPOSITION (MAVSDK goto_location): LOITER towards ``target``; in the air only."""
    if not s.armed or not s.in_air:
        return s, Result.TEMPORARILY_REJECTED
    speed = s.speed_m_s
    if math.isfinite(speed_m_s) and speed_m_s > 0:
        speed = min(speed_m_s, s.config.model.max_speed_m_s)
    return replace(s, mode=FlightMode.LOITER, target=target, phase=Phase.IDLE,
                   speed_m_s=speed), Result.ACCEPTED


def change_speed(s: FlightState, speed_m_s: float) -> tuple[FlightState, Result]:
    """DO_CHANGE_SPEED: new cruise speed; non-positive values keep the current one."""
    if not math.isfinite(speed_m_s) or speed_m_s <= 0:
        return s, Result.ACCEPTED
    return replace(s, speed_m_s=min(speed_m_s, s.config.model.max_speed_m_s)), Result.ACCEPTED


def load_mission(s: FlightState, plan: tuple[PlanItem, ...], mission_id: int) -> FlightState:
    """A completed upload (or clear when ``plan`` is empty) replaces the mission.

    Flying in MISSION mode, the new mission is flown from its first item at once; otherwise it
    waits, NOT_STARTED. Clearing in flight loiters where the vehicle is.
    """
    s = replace(s, plan=plan, mission_id=mission_id, current_seq=0, complete=False,
                started=False, reached_seq=-1, hold_until_s=0.0, mission_speed_m_s=math.nan)
    if s.mode is not FlightMode.MISSION:
        return s
    if not plan:
        return _hover(s) if s.in_air else s
    # a new mission while flying one: PX4 keeps its cruise speed and flies item 0 at once
    seq, speed, item_speed = _skip_do(s, 0)
    phase = _mission_phase(s)
    return replace(s, current_seq=seq, speed_m_s=speed, mission_speed_m_s=item_speed,
                   started=True, started_at_s=s.t_s, phase=phase, leg_from=_pos(s),
                   climb_at_s=_climb_at(s) if phase is Phase.CLIMB and s.phase is not Phase.CLIMB
                   else s.climb_at_s)


def set_current(s: FlightState, seq: int) -> tuple[FlightState, bool]:
    """MISSION_SET_CURRENT: continue from item ``seq``; False when out of range."""
    if not 0 <= seq < len(s.plan):
        return s, False
    nseq, speed, item_speed = _skip_do(s, seq)
    if nseq >= len(s.plan):
        return s, False
    s = replace(s, current_seq=nseq, speed_m_s=speed, mission_speed_m_s=item_speed,
                complete=False, hold_until_s=0.0, leg_from=_pos(s))
    if s.mode is FlightMode.MISSION:
        s = replace(s, phase=_mission_phase(s))
    return s, True


def set_gps(s: FlightState, ok: bool) -> FlightState:
    """GPS fix lost or regained; losing it in the air makes PX4 descend (failsafe LAND)."""
    s = replace(s, gps_ok=ok)
    if not ok and s.armed and s.in_air and s.mode is not FlightMode.LAND:
        s, _ = set_mode(s, FlightMode.LAND)
    return s


def set_battery(s: FlightState, pct: float) -> FlightState:
    """Set the remaining charge (fault injection)."""
    return replace(s, battery_pct=min(100.0, max(0.0, pct)))


def place(s: FlightState, point: Point3) -> FlightState:
    """Put the vehicle, armed, hovering in LOITER at ``point``, its autopilot at rest (a test
    knob: a flight's start state without flying there first)."""
    body = reset_autopilot(Body(east_m=point[0], north_m=point[1], up_m=max(point[2], 0.0)))
    landed = LandedState.IN_AIR if point[2] > 0.0 else LandedState.ON_GROUND
    return replace(s, body=body, armed=True, armed_at_s=s.t_s, landed=landed, landed_at_s=None,
                   mode=FlightMode.LOITER, phase=Phase.IDLE, target=(body.east_m, body.north_m,
                                                                      body.up_m),
                   leg_from=None)


def set_disturbance(s: FlightState, disturbance: Disturbance) -> FlightState:
    """Set the airframe's timing faults (speed factor, steady wind); they act from now on."""
    if not (disturbance.speed_factor > 0.0 and math.isfinite(disturbance.speed_factor)):
        raise ValueError(f"speed factor must be a positive number, got {disturbance.speed_factor}")
    return replace(s, disturbance=disturbance)


# ---------------------------------------------------------------- stepping


def _drain(s: FlightState, dt_s: float) -> float:
    if not s.armed:
        return s.battery_pct
    rate = 100.0 / s.config.flight_time_s
    if not s.in_air:
        rate *= 0.1
    return max(0.0, s.battery_pct - rate * dt_s)


def _evolve(s: FlightState, **changes: object) -> FlightState:
    """``dataclasses.replace`` for the two changes of every step (time, battery; the body):
    a copy of the instance's fields, without replace's per-field introspection, which costs
    more than the whole flight model on this record of 40 fields."""
    new = object.__new__(FlightState)
    new.__dict__.update(s.__dict__)
    new.__dict__.update(changes)
    return new


def _fly(s: FlightState, sp: Setpoint, dt_s: float) -> FlightState:
    return _evolve(s, body=step_body(s.body, sp, s.config.model, dt_s, s.disturbance))


def _stop_sp(s: FlightState, target: Point3, speed_m_s: float | None = None,
             descent_m_s: float = math.inf) -> Setpoint:
    return Setpoint(target[0], target[1], target[2],
                    speed_m_s if speed_m_s is not None else s.speed_m_s,
                    descent_m_s=descent_m_s)


def _climb_sp(s: FlightState, target: Point3) -> Setpoint:
    """A take-off climb: MPC_TKO_SPEED, ramped, below MPC_LAND_ALT1 (FlightTaskAuto
    ``_updateTrajConstraints``), the auto climb rate above."""
    m = s.config.model
    if s.body.up_m - s.home[2] < m.takeoff_slow_alt_m:
        return Setpoint(target[0], target[1], target[2], s.speed_m_s,
                        climb_m_s=m.takeoff_speed_m_s,
                        climb_accel_m_s2=m.takeoff_speed_m_s / _TAKEOFF_RAMP_S)
    return _stop_sp(s, target)


_TAKEOFF_RAMP_S = 3.0
"""MPC_TKO_RAMP_T: a take-off's vertical acceleration is MPC_TKO_SPEED over this [s]."""


def _takeoff_climb(s: FlightState, dt_s: float) -> FlightState:
    """Wait on the ground for the spool-up and ramp, then climb towards ``s.target``."""
    if s.body.up_m <= 0.0 and s.t_s < s.climb_at_s:
        return replace(s, body=reset_autopilot(s.body))
    return _fly(s, _climb_sp(s, s.target), dt_s)


def _touchdown(s: FlightState) -> FlightState:
    if s.body.up_m <= 0.0 and s.in_air:
        return replace(s, landed=LandedState.ON_GROUND, landed_at_s=s.t_s, phase=Phase.IDLE,
                       body=reset_autopilot(s.body))
    return s


def _descend(s: FlightState, dt_s: float) -> FlightState:
    s = replace(s, landed=LandedState.LANDING)
    sp = _stop_sp(s, (s.target[0], s.target[1], -1.0), descent_m_s=_descent_cap(s))
    return _touchdown(_fly(s, sp, dt_s))


def _climb_done(s: FlightState) -> bool:
    """PX4 accepts a take-off altitude within NAV_MC_ALT_RAD."""
    return s.body.up_m >= s.target[2] - s.config.model.alt_accept_m


def _advance(s: FlightState, from_seq: int) -> FlightState:
    """Item ``from_seq`` is reached: run the DO items after it and move to the next nav item."""
    nseq, speed, item_speed = _skip_do(s, from_seq + 1)
    reached = s.plan[from_seq]
    leg_from = _item_target(s, reached) if reached.kind.is_nav else _pos(s)
    s = replace(s, reached_seq=nseq - 1, reached_count=s.reached_count + 1, speed_m_s=speed,
                mission_speed_m_s=item_speed, hold_until_s=0.0, leg_from=leg_from)
    if nseq >= len(s.plan):
        last = s.plan[from_seq]
        hover = _item_target(s, last) if last.kind.is_nav else _braking_point(s)
        if not s.in_air:
            hover = _pos(s)
        return replace(s, complete=True, current_seq=len(s.plan) - 1, mode=FlightMode.LOITER,
                       target=hover, phase=Phase.IDLE)
    return replace(s, current_seq=nseq, phase=Phase.FLY)


def _next_position(s: FlightState, item: PlanItem) -> tuple[float, float] | None:
    """The navigator's "next" setpoint: the next item with a position, when the vehicle is to
    fly through ``item`` (no hold time); None makes it stop at ``item``."""
    if item.hold_s > 0.0 or item.kind is not StepKind.WAYPOINT:
        return None
    nseq, _, _ = _skip_do(s, item.seq + 1)
    if nseq >= len(s.plan) or s.plan[nseq].kind not in (StepKind.WAYPOINT, StepKind.LOITER):
        return None
    nxt = _item_target(s, s.plan[nseq])
    return (nxt[0], nxt[1])


def _waypoint_sp(s: FlightState, item: PlanItem, target: Point3) -> Setpoint:
    frm = s.leg_from if s.leg_from is not None else _pos(s)
    return Setpoint(target[0], target[1], target[2], s.speed_m_s,
                    accept_radius_m=item.accept_radius_m, next=_next_position(s, item),
                    previous=(frm[0], frm[1]))


def _mission_step(s: FlightState, dt_s: float) -> FlightState:
    if not s.plan or s.complete or s.current_seq >= len(s.plan):
        return _fly(s, _stop_sp(s, s.target), dt_s)
    item = s.plan[s.current_seq]
    if s.phase is Phase.CLIMB or not s.in_air:
        first_up = _item_target(s, item)[2] if item.kind is not StepKind.LAND else 0.0
        climb_up = max(first_up, s.home[2] + s.config.takeoff_alt_m)
        if not s.in_air or s.phase is not Phase.CLIMB:  # the climb starts over this point
            climb_at = s.climb_at_s if s.phase is Phase.CLIMB else _climb_at(s)
            s = replace(s, phase=Phase.CLIMB, landed=LandedState.TAKEOFF, landed_at_s=None,
                        target=(s.body.east_m, s.body.north_m, climb_up), climb_at_s=climb_at)
        elif s.target[2] != climb_up:  # a new mission (or item) during the climb
            s = replace(s, target=(s.target[0], s.target[1], climb_up))
        s = _takeoff_climb(s, dt_s)
        if _climb_done(s):
            s = replace(s, landed=LandedState.IN_AIR, phase=Phase.FLY, leg_from=_pos(s))
            if item.kind is StepKind.TAKEOFF:
                s = _advance(s, item.seq)
        return s
    if s.landed is not LandedState.IN_AIR and s.phase is not Phase.DESCEND:
        s = replace(s, landed=LandedState.IN_AIR)  # e.g. a LAND interrupted by the mission
    if item.kind is StepKind.RTL:
        s = replace(s, reached_seq=item.seq, reached_count=s.reached_count + 1, complete=True)
        s, _ = set_mode(s, FlightMode.RTL)
        return s
    if item.kind is StepKind.LAND:
        target = _item_target(s, item)
        if s.phase is not Phase.DESCEND:
            s = _fly(s, _stop_sp(s, (target[0], target[1], s.body.up_m)), dt_s)
            if math.hypot(target[0] - s.body.east_m, target[1] - s.body.north_m) < 0.5:
                s = replace(s, phase=Phase.DESCEND, target=(target[0], target[1], 0.0))
            return s
        s = _descend(s, dt_s)
        if not s.in_air:
            s = replace(s, complete=True, reached_seq=item.seq,
                        reached_count=s.reached_count + 1)
        return s
    target = _item_target(s, item)
    if s.phase is Phase.HOLD:
        s = _fly(s, _stop_sp(s, target), dt_s)
        return _advance(s, item.seq) if s.t_s >= s.hold_until_s else s
    s = _fly(s, _waypoint_sp(s, item, target), dt_s)
    dh = math.hypot(target[0] - s.body.east_m, target[1] - s.body.north_m)
    if dh > item.accept_radius_m or abs(target[2] - s.body.up_m) > s.config.model.alt_accept_m:
        return s
    if item.kind is StepKind.LOITER:
        return replace(s, phase=Phase.HOLD, hold_until_s=math.inf, reached_seq=item.seq,
                       reached_count=s.reached_count + 1)
    if item.hold_s > 0.0 and item.kind is StepKind.WAYPOINT:
        return replace(s, phase=Phase.HOLD, hold_until_s=s.t_s + item.hold_s)
    return _advance(s, item.seq)


def _rtl_step(s: FlightState, dt_s: float) -> FlightState:
    if s.phase is not Phase.DESCEND and s.landed is not LandedState.IN_AIR:
        s = replace(s, landed=LandedState.IN_AIR)  # RTL during a take-off climb or a landing
    if s.phase is Phase.CLIMB:
        s = _fly(s, _stop_sp(s, s.target), dt_s)
        if _climb_done(s):
            s = replace(s, phase=Phase.RETURN, target=(s.home[0], s.home[1], s.target[2]))
        return s
    if s.phase is Phase.RETURN:
        s = _fly(s, _stop_sp(s, s.target, s.config.cruise_speed_m_s), dt_s)
        if math.hypot(s.target[0] - s.body.east_m, s.target[1] - s.body.north_m) < 0.5:
            s = replace(s, phase=Phase.DESCEND, target=(s.home[0], s.home[1], 0.0))
        return s
    return _descend(s, dt_s)


def _ground_step(s: FlightState) -> FlightState:
    """Armed on the ground and not taking off: auto-disarm like PX4."""
    c = s.config
    if s.landed_at_s is not None:
        if s.t_s - s.landed_at_s < c.disarm_land_s:
            return s
    elif s.t_s - s.armed_at_s < c.disarm_preflight_s:
        return s
    mode = s.mode
    if mode is FlightMode.RTL:
        mode = s.mode_before_rtl
    elif mode in (FlightMode.LAND, FlightMode.TAKEOFF):
        mode = FlightMode.LOITER
    return replace(s, armed=False, mode=mode, target=_pos(s), phase=Phase.IDLE)


def _wants_takeoff(s: FlightState) -> bool:
    if s.mode is FlightMode.TAKEOFF:
        return s.target[2] > 0.0
    return s.mode is FlightMode.MISSION and bool(s.plan) and not s.complete


def step(s: FlightState, dt_s: float) -> FlightState:
    """Advance the vehicle by ``dt_s`` simulated seconds; pure."""
    s = _evolve(s, t_s=s.t_s + dt_s, battery_pct=_drain(s, dt_s))
    if not s.armed:
        if s.body.up_m > 0.0 or s.in_air:  # forced disarm in the air: it drops
            s = replace(s, body=reset_autopilot(replace(
                s.body, up_m=0.0, v_east_m_s=0.0, v_north_m_s=0.0, v_up_m_s=0.0)),
                landed=LandedState.ON_GROUND)
        return s
    if not s.in_air and not _wants_takeoff(s):
        return _ground_step(s)
    if s.mode is FlightMode.MISSION:
        return _mission_step(s, dt_s)
    if s.mode is FlightMode.RTL:
        return _rtl_step(s, dt_s)
    if s.mode is FlightMode.LAND:
        return _descend(s, dt_s)
    if s.mode is FlightMode.TAKEOFF:
        s = replace(s, landed=LandedState.TAKEOFF, landed_at_s=None)
        s = _takeoff_climb(s, dt_s)
        if _climb_done(s):  # PX4 then holds the take-off altitude
            s = replace(s, mode=FlightMode.LOITER, landed=LandedState.IN_AIR, phase=Phase.IDLE,
                        target=(s.body.east_m, s.body.north_m, s.target[2]))
        return s
    if s.landed is not LandedState.IN_AIR:
        s = replace(s, landed=LandedState.IN_AIR)
    return _fly(s, _stop_sp(s, s.target), dt_s)
