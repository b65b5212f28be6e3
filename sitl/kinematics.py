"""The simulated multicopter flies like PX4 on SIH: a pure ``step_body(body, setpoint, model, dt)``.

Each control step (``FlightModel.control_dt_s``; ``step_body`` splits its ``dt`` into such steps)
runs PX4's chain, re-implemented from PX4's sources (names cited), with the parameters and the
fitted constants of :class:`planners.flight_model.FlightModel`:

1. **Setpoint** (``FlightTaskAuto`` / ``PositionSmoothing::_generateVelocitySetpoint``): a
   velocity target towards the target, or, while the setpoint turns (``_isTurning``), towards
   the L1 point on the line previous -> target (``_getL1Point``), at PX4's speed limit
   (:func:`planners.flight_model.speed_limit_at`: the corner speed at the target and a stop at
   the item after it); in a turn the speed does not rise above the one before the turn.
2. **Smoother** (``sitl.smoothing``): each axis advances along its jerk-limited profile, slowed
   by ``stretch = 1 - min(e / MPC_XY_ERR_MAX, 1)`` while the vehicle lags the setpoint by ``e``
   (``_generateTrajectory``), then re-plans to the new target, axes synchronised.
3. **Controller** (``PositionControl``)::

       v_sp  = v_traj + MPC_XY_P * (p_traj - p)                   (|v_sp| <= MPC_XY_VEL_MAX)
       a_sp  = a_traj + P * (v_sp - v) + I - D * a               (|a_sp| <= tilt limit)
       I    += Ki * ((v_sp - v) - 2 / P * (a_sp - a_produced) - leak * a_sp) * dt

4. **Airframe** (SIH quadx): the produced acceleration arrives with a first-order lag, and the
   drag acts on the airspeed::

       f    += (a_produced - f) * dt / attitude_lag
       dv/dt = f - drag * (v - wind)

   Vertically the height follows its smoothed setpoint with a first-order lag.

Two timing faults act where a real airframe's would: ``speed_factor`` scales the cruise speed the
setpoint is planned with (the vehicle flies F times the commanded speed, brakes for it, and is
still capped by the tilt limit), and a steady ``wind`` adds to the drag, which the integrator
has to hold off (a tracking error after every change of heading, and less ground speed upwind
near the tilt limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from planners.flight_model import DEFAULT_MODEL, FlightModel, speed_from_distance_at, speed_limit_at
from sitl.smoothing import Axis, advance, plan, synchronise

__all__ = ["Body", "Disturbance", "Setpoint", "reset_autopilot", "step_body"]

Point2 = tuple[float, float]


@dataclass(frozen=True)
class Disturbance:
    """Timing faults of the airframe (``Vehicle.control``: ``speed-factor``, ``wind``)."""

    speed_factor: float = 1.0
    """The vehicle flies this many times its commanded cruise speed [-]."""
    wind_east_m_s: float = 0.0
    """Steady wind, the velocity of the air, east [m/s]."""
    wind_north_m_s: float = 0.0
    """Steady wind, north [m/s]."""


CALM = Disturbance()


@dataclass(frozen=True)
class Body:
    """Position and velocity in the local ENU frame, and the autopilot's memory."""

    east_m: float = 0.0
    """East of the origin [m]."""
    north_m: float = 0.0
    """North of the origin [m]."""
    up_m: float = 0.0
    """Height above the ground (= above the origin) [m]."""
    v_east_m_s: float = 0.0
    """East velocity [m/s]."""
    v_north_m_s: float = 0.0
    """North velocity [m/s]."""
    v_up_m_s: float = 0.0
    """Vertical velocity, positive up [m/s]."""
    yaw_rad: float = 0.0
    """Heading, clockwise from north [rad]; follows the horizontal velocity."""
    traj: tuple[Axis, Axis, Axis] | None = None
    """The smoothed setpoint (east, north, up); None: starts at the body's state."""
    integ_east: float = 0.0
    """Velocity integrator, east [m/s^2]: the drag compensation the controller has built up."""
    integ_north: float = 0.0
    """Velocity integrator, north [m/s^2]."""
    force_east: float = 0.0
    """Horizontal specific force the airframe produces, east [m/s^2]."""
    force_north: float = 0.0
    """Horizontal specific force, north [m/s^2]."""
    turn_cap_m_s: float = 0.0
    """PositionSmoothing's ``_max_speed_previous``: the speed limit held through a turn [m/s]."""

    @property
    def ground_speed_m_s(self) -> float:
        """Horizontal speed [m/s]."""
        return math.hypot(self.v_east_m_s, self.v_north_m_s)


@dataclass(frozen=True)
class Setpoint:
    """What the navigator asks for: PX4's position setpoint triplet, reduced."""

    east_m: float
    """Target east [m]."""
    north_m: float
    """Target north [m]."""
    up_m: float
    """Target height [m]."""
    speed_m_s: float
    """Horizontal cruise speed [m/s]."""
    accept_radius_m: float = 0.0
    """The target's acceptance radius: the corner speed is planned on it, and the setpoint
    turns only outside it [m]."""
    next: Point2 | None = None
    """The item after the target (east, north) [m]: the vehicle flies through the target
    towards it; None: it stops at the target."""
    previous: Point2 | None = None
    """Where the leg to the target began (east, north) [m]: the line a turn joins; None: the
    target is approached directly."""
    climb_m_s: float = math.inf
    """Climb-rate cap below FlightModel.climb_m_s [m/s]."""
    descent_m_s: float = math.inf
    """Descent-rate cap below FlightModel.descent_m_s [m/s]."""
    climb_accel_m_s2: float = math.inf
    """Vertical acceleration cap (a take-off ramps at MPC_TKO_SPEED / MPC_TKO_RAMP_T) [m/s^2]."""


def reset_autopilot(body: Body) -> Body:
    """The body at rest in the autopilot's eyes: on the ground, or after a disarm."""
    return replace(body, traj=None, integ_east=0.0, integ_north=0.0, force_east=0.0,
                   force_north=0.0, turn_cap_m_s=0.0)


def _l1_point(px: float, py: float, prev: Point2, tx: float, ty: float,
              l1_m: float) -> Point2:
    """PositionSmoothing ``_getL1Point``: on the line prev -> target, ``l1_m`` from the
    setpoint (or its foot on the line when it is farther than that)."""
    ux, uy = tx - prev[0], ty - prev[1]
    n = math.hypot(ux, uy)
    if n < 1e-6:
        return tx, ty
    ux, uy = ux / n, uy / n
    along = (px - prev[0]) * ux + (py - prev[1]) * uy
    cx, cy = prev[0] + ux * along, prev[1] + uy * along
    cross = math.hypot(cx - px, cy - py)
    ahead = math.sqrt(l1_m * l1_m - cross * cross) if l1_m > cross else 0.0
    return cx + ahead * ux, cy + ahead * uy


def _vertical_target(z: float, sp: Setpoint, model: FlightModel) -> tuple[float, float, float]:
    """(velocity target, speed cap, acceleration cap) of the height setpoint."""
    dz = sp.up_m - z
    if dz >= 0.0:
        cap = min(sp.climb_m_s, model.climb_m_s)
        accel = min(sp.climb_accel_m_s2, model.climb_accel_m_s2)
    else:
        cap = min(sp.descent_m_s, model.descent_m_s)
        accel = model.descent_accel_m_s2
    v = min(cap, speed_from_distance_at(abs(dz), 0.0, accel, model.jerk_m_s3))
    return math.copysign(v, dz), cap, accel


def step_body(body: Body, sp: Setpoint, model: FlightModel = DEFAULT_MODEL, dt_s: float = 0.05,
              disturbance: Disturbance = CALM) -> Body:
    """Advance ``body`` by ``dt_s`` seconds towards ``sp``; pure."""
    n = max(1, math.ceil(dt_s / model.control_dt_s - 1e-9))
    h = dt_s / n
    x, y, z = body.east_m, body.north_m, body.up_m
    vx, vy, vz = body.v_east_m_s, body.v_north_m_s, body.v_up_m_s
    ix, iy = body.integ_east, body.integ_north
    fx, fy = body.force_east, body.force_north
    cap_prev = body.turn_cap_m_s
    if body.traj is None:
        tx_ax, ty_ax, tz_ax = Axis(0.0, vx, x), Axis(0.0, vy, y), Axis(0.0, vz, z)
    else:
        tx_ax, ty_ax, tz_ax = body.traj
    ax_meas = ay_meas = 0.0
    j_max, a_max, v_max = model.jerk_m_s3, model.accel_m_s2, model.max_speed_m_s
    cruise = min(sp.speed_m_s * disturbance.speed_factor, v_max * disturbance.speed_factor)
    radius = sp.accept_radius_m
    nxt = sp.next if sp.next is not None else (sp.east_m, sp.north_m)
    wx, wy = disturbance.wind_east_m_s, disturbance.wind_north_m_s
    kp, kv, ki, kd = model.pos_gain_per_s, model.vel_p_per_s, model.vel_i_per_s2, model.vel_d
    arw = 2.0 / kv
    leak = model.integrator_leak
    a_tilt = model.tilt_accel_m_s2
    drag = model.drag_per_s
    k_att = min(1.0, h / model.attitude_lag_s)
    k_up = min(1.0, h / model.vert_lag_s)
    for _ in range(n):
        # 1. the velocity target of the setpoint (PositionSmoothing)
        px, py = tx_ax.pos, ty_ax.pos
        pvx, pvy = tx_ax.vel, ty_ax.vel
        dtx, dty = sp.east_m - px, sp.north_m - py
        d_target = math.hypot(dtx, dty)
        v_traj = math.hypot(pvx, pvy)
        turning = (v_traj > 0.2 and d_target > radius
                   and (pvx * dtx + pvy * dty) < model.turning_cos * v_traj * d_target)
        cx, cy = sp.east_m, sp.north_m
        if turning and sp.previous is not None:
            cx, cy = _l1_point(px, py, sp.previous, sp.east_m, sp.north_m,
                               max(radius, model.l1_min_m))
        speed = speed_limit_at(px, py, sp.east_m, sp.north_m, nxt[0], nxt[1], radius, cruise,
                               model)
        if turning:
            speed = min(cap_prev, speed)
        else:
            cap_prev = speed
        ux, uy = cx - px, cy - py
        un = math.hypot(ux, uy)
        if un > 1e-6:
            vtx, vty = ux / un * speed, uy / un * speed
        else:
            vtx = vty = 0.0
        vtz, cap_z, acc_z = _vertical_target(tz_ax.pos, sp, model)
        settled_z = (vtz == 0.0 and tz_ax.vel == 0.0 and tz_ax.accel == 0.0)
        # 2. the smoother, slowed while the vehicle lags it
        ex, ey = px - x, py - y
        stretch = 1.0
        if ex * pvx + ey * pvy >= 0.0:
            stretch = 1.0 - min(math.hypot(ex, ey) / model.max_error_m, 1.0)
        tau = h * stretch
        tx_ax = plan(*advance(tx_ax, tau)[:3], vtx, j_max, a_max, v_max)
        ty_ax = plan(*advance(ty_ax, tau)[:3], vty, j_max, a_max, v_max)
        if not settled_z:  # a height at rest on its target needs no planning
            tz_ax = plan(*advance(tz_ax, tau)[:3], vtz, j_max, acc_z, cap_z)
        tx_ax, ty_ax, tz_ax = synchronise((tx_ax, ty_ax, tz_ax), j_max, (a_max, a_max, acc_z))
        # 3. the position and velocity controller; the setpoint is now a step ahead of the
        # body, so the body's position is taken a step ahead too (else the error is biased by
        # v * h and the result depends on the step)
        vspx = tx_ax.vel + kp * (tx_ax.pos - x - vx * h)
        vspy = ty_ax.vel + kp * (ty_ax.pos - y - vy * h)
        vsp = math.hypot(vspx, vspy)
        if vsp > v_max:
            vspx, vspy = vspx * v_max / vsp, vspy * v_max / vsp
        evx, evy = vspx - vx, vspy - vy
        asx = tx_ax.accel + kv * evx + ix - kd * ax_meas
        asy = ty_ax.accel + kv * evy + iy - kd * ay_meas
        a_sp = math.hypot(asx, asy)
        if a_sp > a_tilt:
            gx, gy = asx * a_tilt / a_sp, asy * a_tilt / a_sp
        else:
            gx, gy = asx, asy
        ix += ki * (evx - arw * (asx - gx) - leak * asx) * h
        iy += ki * (evy - arw * (asy - gy) - leak * asy) * h
        # 4. the airframe
        fx += (gx - fx) * k_att
        fy += (gy - fy) * k_att
        ax_meas = fx - drag * (vx - wx)
        ay_meas = fy - drag * (vy - wy)
        vx += ax_meas * h
        vy += ay_meas * h
        x += vx * h
        y += vy * h
        vz_sp = tz_ax.vel + (tz_ax.pos - z - vz * h) / model.vert_lag_s
        vz += (vz_sp - vz) * k_up
        z += vz * h
        if z <= 0.0:
            z, vz = 0.0, max(vz, 0.0)
    yaw = math.atan2(vx, vy) if math.hypot(vx, vy) > 0.5 else body.yaw_rad
    return Body(x, y, z, vx, vy, vz, yaw, (tx_ax, ty_ax, tz_ax), ix, iy, fx, fy, cap_prev)
