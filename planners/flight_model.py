"""How PX4 flies a waypoint mission: its parameters, the airframe's, and its waypoint-speed rule.

One model, shared: :mod:`planners.flight_predict` predicts the timing of a mission from it, and
the project's simulated vehicle (``sitl``) flies with it, so the planner's clock and the
simulator's agree by construction. Both are fitted to recordings of real PX4 (main @02e73e3b6f,
SIH quadx, default parameters; ``bench/px4_fit.py``).

The chain it describes, in PX4's own terms:

1. The navigator (``navigator/mission_block.cpp`` ``is_mission_item_reached_or_completed``)
   makes the next item current once the vehicle is within the item's acceptance radius
   (horizontally) and ``NAV_MC_ALT_RAD`` (vertically).
2. The flight task (``FlightTaskAuto`` + ``PositionSmoothing``) turns the triplet (previous,
   current, next) into a velocity target: towards the current item (or, in a turn, towards an
   L1 point on the new leg), at the largest speed from which it can still slow down to the speed
   allowed at the item and at the one after it (:func:`speed_limit`, PX4's
   ``computeXYSpeedFromWaypoints``). A jerk- and acceleration-limited smoother
   (``VelocitySmoothing``) follows that target; it is slowed down in time while the vehicle
   lags it (``MPC_XY_ERR_MAX``).
3. The position controller (``PositionControl``) tracks the smoothed setpoint: a P loop on
   position, a PID loop on velocity with the smoother's acceleration fed forward, the tilt
   limit, and anti-windup on the integrator.
4. The airframe (SIH quadx): linear drag ``SIH_KDV / SIH_MASS`` = 1 /s, so the integrator
   has to build up the drag compensation on every acceleration (the slow creep to cruise), and
   the tilt limit caps the steady speed below 10 m/s.

This module holds the model and PX4's speed rule on floats (the simulated vehicle evaluates it
every control step and does not load numpy); :mod:`planners.flight_rules` is the same rule
vectorised over any leading axes (a particle swarm ``(n, k, 2)`` in one call).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "DEFAULT_MODEL",
    "FlightModel",
    "speed_from_distance_at",
    "speed_limit_at",
    "top_speed_m_s",
]


@dataclass(frozen=True)
class FlightModel:
    """PX4's parameters that shape a mission's timing (PX4 names, defaults of PX4 main), the
    SIH airframe's, and the constants fitted to the recordings (marked *fitted*)."""

    # --- the navigator
    default_cruise_m_s: float = 5.0
    """MPC_XY_CRUISE: the speed of a mission until its first DO_CHANGE_SPEED item runs
    (MAVSDK sends each item's speed after it, so that is when the first waypoint is reached;
    the navigator resets the cruise speed when a mission starts) [m/s]."""
    alt_accept_m: float = 0.8
    """NAV_MC_ALT_RAD: vertical acceptance of a waypoint [m]."""

    # --- the flight task: PositionSmoothing / VelocitySmoothing
    max_speed_m_s: float = 12.0
    """MPC_XY_VEL_MAX: no horizontal speed (cruise or setpoint) above this [m/s]."""
    accel_m_s2: float = 3.0
    """MPC_ACC_HOR: horizontal acceleration of the smoothed setpoint [m/s^2]."""
    jerk_m_s3: float = 4.0
    """MPC_JERK_AUTO: jerk of the smoothed setpoint [m/s^3]."""
    turn_gain: float = 0.5
    """MPC_XY_TRAJ_P: share of MPC_ACC_HOR the corner speed is planned with [-]."""
    max_error_m: float = 2.0
    """MPC_XY_ERR_MAX: the smoothed setpoint stops advancing when the vehicle lags it by this
    much (it advances at ``1 - error / MPC_XY_ERR_MAX`` of its pace) [m]."""
    l1_min_m: float = 5.0
    """PositionSmoothing's L1 distance in turns: max(acceptance radius, this) [m]."""
    turning_cos: float = 0.98
    """PositionSmoothing ``_isTurning``: the setpoint is turning while the cosine between its
    velocity and the direction to the target is below this (about 11 degrees) [-]."""

    # --- the position controller: PositionControl
    pos_gain_per_s: float = 0.95
    """MPC_XY_P: velocity setpoint per metre of position error [1/s]."""
    vel_p_per_s: float = 1.8
    """MPC_XY_VEL_P_ACC: acceleration per m/s of velocity error [1/s]."""
    vel_i_per_s2: float = 0.4
    """MPC_XY_VEL_I_ACC: acceleration per m/s of integrated velocity error [1/s^2]. With the
    drag, this integrator is what takes 20 s to bring the vehicle up to its cruise speed."""
    vel_d: float = 0.2
    """MPC_XY_VEL_D_ACC: acceleration per m/s^2 of measured acceleration [-]."""
    integrator_leak: float = 0.02
    """*fitted* PositionControl's anti-windup bleeds the integrator by this share of the
    acceleration setpoint: PX4 converts acceleration to thrust with MPC_THR_HOVER = 0.5 while
    SIH hovers at 0.49, so the produced acceleration is always a little short of the setpoint.
    It leaves the steady speed that much below the command (5 m/s flies 4.9-4.95) [-]."""

    # --- the airframe (SIH quadx)
    drag_per_s: float = 1.0
    """SIH_KDV / SIH_MASS: linear drag, deceleration per m/s of airspeed [1/s]."""
    tilt_accel_m_s2: float = 9.62
    """*fitted* The largest horizontal acceleration at the tilt limit, about
    g * tan(MPC_TILTMAX_AIR = 45 deg): with the drag it caps the steady speed at
    ``tilt_accel / drag`` (a commanded 10 or 11 m/s holds 9.6-9.8) [m/s^2]."""
    attitude_lag_s: float = 0.25
    """*fitted* Time constant of the attitude and thrust response to an acceleration setpoint,
    about 1 / MC_ROLL_P [s]."""
    control_dt_s: float = 0.05
    """Step of the simulated control loop (PX4 runs it at 50-250 Hz); the fitted constants
    hold for this step [s]."""

    # --- vertical and take-off
    takeoff_delay_s: float = 4.45
    """*fitted* From arming in MISSION mode to the start of the climb: COM_SPOOLUP_TIME (1 s)
    and the take-off ramp MPC_TKO_RAMP_T (3 s) [s]."""
    takeoff_speed_m_s: float = 1.5
    """MPC_TKO_SPEED: climb rate of a take-off below MPC_LAND_ALT1 [m/s]."""
    takeoff_slow_alt_m: float = 10.0
    """MPC_LAND_ALT1: above this height a take-off climbs at MPC_Z_V_AUTO_UP [m]."""
    climb_m_s: float = 3.0
    """MPC_Z_V_AUTO_UP: climb rate in auto modes [m/s]."""
    descent_m_s: float = 1.5
    """MPC_Z_V_AUTO_DN: descent rate in auto modes [m/s]."""
    climb_accel_m_s2: float = 4.0
    """MPC_ACC_UP_MAX: upward acceleration of the setpoint (and its braking rule) [m/s^2]."""
    descent_accel_m_s2: float = 3.0
    """MPC_ACC_DOWN_MAX: downward acceleration of the setpoint [m/s^2]."""
    vert_lag_s: float = 0.25
    """*fitted* Time constant of the height's response to its setpoint [s]."""

    # --- the predictor's constants (planners.flight_predict), fitted to the simulated chain
    ramp_delay_s: float = 0.207
    """*fitted* From a change of target (the start command, a corner) to the vehicle speeding
    up: PX4's mode switch and the attitude response [s]."""
    ramp_accel_m_s2: float = 1.827
    """*fitted* The vehicle's acceleration while the setpoint pulls it up to speed: below
    MPC_ACC_HOR because it lags the setpoint and the drag grows with the speed [m/s^2]."""
    creep_share: float = 0.318
    """*fitted* Share of a speed step that the vehicle gains only slowly, as the velocity
    integrator builds up the drag compensation [-]."""
    creep_time_s: float = 4.539
    """*fitted* Time constant of that slow part [s]."""
    brake_offset_m: float = 2.522
    """*fitted* The vehicle brakes for an item as if it were this much farther than it is:
    it lags its setpoint (positive: brakes later) [m]."""
    pass_lag_s: float = 0.3
    """*fitted* The vehicle follows a dip of the setpoint's speed with about this time
    constant, so a short dip (a gentle corner at a small acceptance radius) slows it down only
    partly [s]."""
    turn_delay_s_per_rad: float = 1.563
    """*fitted* After a corner that slowed it down, the vehicle turns this long per radian of
    turn before it speeds up again [s/rad]."""
    turn_dip: float = 2.35
    """*fitted* In a corner the speed dips to ``cos(turn / 2) ** turn_dip`` of the speed at
    the switch: the smoother swings each axis' velocity over at MPC_ACC_HOR, so the velocity
    vector cuts across the turn [-]."""
    corner_cut: float = 1.0
    """*fitted* The flown corner is a circle tangent to both legs this many acceptance radii
    from the item (PX4 switches to the next item at the radius and turns from there) [-]."""

    def __post_init__(self) -> None:
        positive = ("default_cruise_m_s", "max_speed_m_s", "accel_m_s2", "jerk_m_s3",
                    "turn_gain", "max_error_m", "pos_gain_per_s", "vel_p_per_s", "drag_per_s",
                    "tilt_accel_m_s2", "attitude_lag_s", "control_dt_s", "takeoff_speed_m_s",
                    "climb_m_s", "descent_m_s", "climb_accel_m_s2", "descent_accel_m_s2",
                    "vert_lag_s",
                    "creep_time_s", "ramp_accel_m_s2", "pass_lag_s")
        for name in positive:
            value = float(getattr(self, name))
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"FlightModel.{name} must be a positive number, got {value}")

    @property
    def steady_speed_limit_m_s(self) -> float:
        """The fastest the airframe holds, at the tilt limit against the drag [m/s]."""
        return self.tilt_accel_m_s2 / self.drag_per_s

    def steady_speed_m_s(self, command_m_s: float) -> float:
        """The speed the vehicle settles at for a commanded cruise speed [m/s]."""
        command = min(command_m_s, self.max_speed_m_s)
        return min(command / (1.0 + self.integrator_leak), self.steady_speed_limit_m_s)


DEFAULT_MODEL = FlightModel()
"""PX4 main with default parameters on the SIH quadx airframe, as recorded."""


def top_speed_m_s(model: FlightModel | None, vehicle_max_m_s: float) -> float:
    """The fastest a vehicle holds: its top speed, and with a model its steady limit [m/s]."""
    return vehicle_max_m_s if model is None else min(vehicle_max_m_s,
                                                     model.steady_speed_limit_m_s)


# ---------------------------------------------------------------- PX4's speed rule on floats
# planners.flight_rules has the same rule on arrays; a property test holds the two equal.


def speed_from_distance_at(distance_m: float, final_speed_m_s: float, accel_m_s2: float,
                           jerk_m_s3: float) -> float:
    """The largest speed from which a vehicle slows to ``final_speed_m_s`` within
    ``distance_m`` (PX4 ``TrajMath.hpp`` ``computeMaxSpeedFromDistance``) [m/s].

    PX4 assumes a constant deceleration ``a`` that starts only after a delay of ``2 a / j``
    (the time to swing the acceleration round at jerk ``j``), which gives
    ``v**2 + (4 a**2 / j) v = 2 a d + v_f**2``; the result is never below ``v_f``.
    """
    d = max(distance_m, 0.0)
    b = 4.0 * accel_m_s2 * accel_m_s2 / jerk_m_s3
    v = 0.5 * (-b + math.sqrt(b * b + 4.0 * (2.0 * accel_m_s2 * d
                                              + final_speed_m_s * final_speed_m_s)))
    return max(v, final_speed_m_s)


def _entry_speed_at(sx: float, sy: float, tx: float, ty: float, nx: float, ny: float,
                    exit_speed: float, radius: float, cruise: float, model: FlightModel,
                    ) -> float:
    d_next = math.hypot(tx - nx, ty - ny)
    at_target = 0.0
    if d_next > 1e-3 and d_next >= radius:
        ux, uy = tx - sx, ty - sy
        wx, wy = nx - tx, ny - ty
        nu = math.hypot(ux, uy)
        turn = 0.0
        if nu > 1e-3:
            cos = (ux * wx + uy * wy) / (nu * d_next)
            turn = math.acos(max(-1.0, min(1.0, cos)))
        alpha = math.pi - turn
        corner = math.inf
        if alpha < math.pi - 1e-9:
            corner = math.sqrt(model.turn_gain * model.accel_m_s2 * radius
                               * math.tan(alpha / 2.0))
        at_target = min(corner, exit_speed, cruise)
    d = math.hypot(sx - tx, sy - ty)
    return min(cruise, speed_from_distance_at(d, at_target, model.accel_m_s2, model.jerk_m_s3))


def speed_limit_at(x_m: float, y_m: float, target_x_m: float, target_y_m: float,
                   next_x_m: float, next_y_m: float, radius_m: float, cruise_m_s: float,
                   model: FlightModel = DEFAULT_MODEL) -> float:
    """The speed PX4's setpoint may have at ``(x, y)`` flying to the target, then the next
    item (``computeXYSpeedFromWaypoints<3>``): it looks two waypoints ahead and plans to stop
    at the next (the navigator's triplet holds no more). The speed at the target is its
    corner speed (a circle tangent to both legs at the acceptance radius, MPC_XY_TRAJ_P *
    MPC_ACC_HOR centripetal), capped by the cruise speed and by a stop at the next item; 0
    when the next item is within the acceptance radius of the target [m/s]."""
    cruise = min(cruise_m_s, model.max_speed_m_s)
    exit_speed = _entry_speed_at(target_x_m, target_y_m, next_x_m, next_y_m, next_x_m, next_y_m,
                                 0.0, radius_m, cruise, model)
    return _entry_speed_at(x_m, y_m, target_x_m, target_y_m, next_x_m, next_y_m, exit_speed,
                           radius_m, cruise, model)
