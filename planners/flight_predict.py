"""When PX4 will be where on a waypoint mission: the timing predictor of the flight model.

Closed forms of what the simulated chain (``sitl.kinematics``) does with the same
:class:`planners.flight_model.FlightModel`, with constants fitted to it and checked against the
recordings of real PX4 (``bench/px4_fit.py``). Along the path, leg by leg (a leg ends where the
navigator switches to the next item, at the item's acceptance radius):

* **Speeding up** from a speed ``u`` (the start, or a corner) towards the steady speed ``W``
  (the command less the integrator's leak, never above the tilt limit)::

      v(tau) = u + (W - u) * ((1 - c) * ramp(tau) + c * creep(tau))
      ramp   = clip((tau - t_d) / T_f, 0, 1),   T_f = (1 - c) |W - u| / a_f
      creep  = 1 - exp(-max(tau - t_d - T_f, 0) / T_c)

  The fast part is the smoothed setpoint pulling the vehicle along; the slow part, a share
  ``c`` of the step, is the drag compensation the velocity integrator has to build up (PX4 from
  a hover at 8 m/s: 6 m/s after 3.6 s, 7 m/s after 10 s, 7.9 m/s after 22 s).
* **Slowing down** for an item along PX4's own limit (``speed_from_distance`` to the corner
  speed PX4 plans there, :func:`planners.flight_model.passing_speeds`), as if the item were
  ``brake_offset_m`` farther. The vehicle follows a short dip of the setpoint only partly: it
  passes the switch at ``v_eff = v_arr - (v_arr - v_plan) * (1 - exp(-t_b / pass_lag_s))``,
  with ``t_b`` the time PX4's limit takes to slow from the arrival speed to the planned one. A
  corner that needs no slowing down does not interrupt the speeding up.
* **Turning**: after a corner that slowed it down the vehicle flies on at ``v_eff`` for
  ``turn_delay_s_per_rad`` per radian of turn before it speeds up again; it flies the corner on
  a circle tangent to both legs ``corner_cut`` acceptance radii from the item.

:func:`predict` is that model for one path, with the timed polyline; ``planners.flight_batch`` a
vectorised closed-form version for a swarm of candidate paths ``(n, k, 2)`` (the PSO cost): the
same ingredients, with each corner's arrival speed taken as the steady speed and the speed-up
losses added leg by leg (within ``tests/test_flight_predict.py``'s tolerance of
:func:`predict`).

**The first leg.** MAVSDK sends each item's speed as a DO_CHANGE_SPEED after its waypoint, and
PX4 resets the cruise speed to MPC_XY_CRUISE when a mission starts, so unless the agent sets the
speed at the start (``Action.set_current_speed`` after ``start_mission``, or MPC_XY_CRUISE), PX4
flies the first leg at MPC_XY_CRUISE = 5 m/s. ``first_leg_speed_m_s`` says which: None (the
default) assumes the agent made PX4 fly the item speed from the start; pass
``model.default_cruise_m_s`` to predict PX4's default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from planners.flight_model import DEFAULT_MODEL, FlightModel, speed_from_distance_at
from planners.flight_rules import speed_from_distance, turn_speed
from planners.geometry import FloatArray

__all__ = [
    "Prediction",
    "predict",
]


@dataclass(frozen=True, eq=False)
class Prediction:
    """The predicted flight of one mission, on a clock that starts at the start command."""

    waypoint_times_s: FloatArray
    """(k,) when the vehicle is at each point: 0 for the start, then when PX4 reports each
    item reached (at its acceptance radius) [s]."""
    stop_s: float
    """When the vehicle has come to rest at the last item [s]."""
    times_s: FloatArray
    """(m,) vertex times of the timed polyline [s], increasing."""
    points: FloatArray
    """(m, 3) ENU vertices [m]: linear interpolation between them stays within the requested
    tolerance of the model's continuous path and speed profile."""
    passing_speeds_m_s: FloatArray
    """(k,) predicted speed at each point's switch (the start's speed, 0 at the stop) [m/s]."""

    def position_at(self, t_s: float) -> FloatArray:
        """ENU position [m] at ``t_s``: the start before 0, the last point after the stop."""
        return np.array([np.interp(t_s, self.times_s, self.points[:, i]) for i in range(3)])


# ---------------------------------------------------------------- one speed-up curve (floats)


class _Curve:
    """A speed-up from ``u`` towards ``w`` (uncapped) that holds ``u`` from ``t0`` for
    ``hold`` first; distances are along the path from ``t0``. Internal: floats only."""

    __slots__ = (
        "cap",
        "dw",
        "hold",
        "m",
        "s_cap",
        "s_td",
        "s_tf",
        "t0",
        "tau_cap",
        "tf",
        "u",
        "v_tf",
        "w",
    )

    def __init__(self, u: float, w: float, cap: float, t0: float, hold: float,
                 m: FlightModel) -> None:
        self.u, self.w, self.cap, self.t0, self.hold, self.m = u, w, cap, t0, hold, m
        c = m.creep_share
        self.dw = w - u
        self.tf = max((1.0 - c) * abs(self.dw) / m.ramp_accel_m_s2, 1e-6)
        td = m.ramp_delay_s
        self.s_td = u * td
        self.v_tf = u + (1.0 - c) * self.dw
        self.s_tf = u * (td + self.tf) + (1.0 - c) * self.dw * self.tf / 2.0
        self.tau_cap = self._cap_tau()
        self.s_cap = self._raw(self.tau_cap)[1] if math.isfinite(self.tau_cap) else math.inf

    def _raw(self, tau: float) -> tuple[float, float, float]:
        """(speed, distance, acceleration) of the uncapped curve ``tau`` after the hold."""
        m = self.m
        c, td, tc = m.creep_share, m.ramp_delay_s, m.creep_time_s
        u, dw, tf = self.u, self.dw, self.tf
        x = tau - td
        if x <= 0.0:
            return u, u * tau, 0.0
        if x <= tf:
            return (u + (1.0 - c) * dw * x / tf, u * tau + (1.0 - c) * dw * x * x / (2.0 * tf),
                    (1.0 - c) * dw / tf)
        y = x - tf
        e = math.exp(-y / tc)
        v = self.v_tf + c * dw * (1.0 - e)
        return v, self.s_tf + self.v_tf * y + c * dw * (y - tc * (1.0 - e)), c * dw * e / tc

    def _cap_tau(self) -> float:
        """``tau`` at which the speed reaches the cap (inf: never)."""
        m = self.m
        c = m.creep_share
        if self.u >= self.cap:
            return 0.0
        if self.w <= self.cap:
            return math.inf
        need = self.cap - self.u
        if need <= (1.0 - c) * self.dw:
            return m.ramp_delay_s + need / ((1.0 - c) * self.dw) * self.tf
        frac = 1.0 - (need - (1.0 - c) * self.dw) / (c * self.dw)
        return m.ramp_delay_s + self.tf - m.creep_time_s * math.log(max(frac, 1e-300))

    def at(self, t: float) -> tuple[float, float, float]:
        """(speed, distance since ``t0``, acceleration) at time ``t``."""
        dt = t - self.t0
        if dt <= self.hold:
            return self.u, (self.u * dt if dt > 0.0 else 0.0), 0.0
        tau = dt - self.hold
        if tau <= self.tau_cap:
            v, s, a = self._raw(tau)
            return (v if v < self.cap else self.cap), self.u * self.hold + s, a
        return self.cap, self.u * self.hold + self.s_cap + self.cap * (tau - self.tau_cap), 0.0

    def time_at(self, s: float) -> float:
        """When the curve has flown ``s`` from ``t0`` (the inverse of :meth:`at`)."""
        u, m = self.u, self.m
        held = u * self.hold
        if s <= held:
            return self.t0 + (s / u if u > 1e-9 else 0.0)
        x = s - held
        base = self.t0 + self.hold
        if x >= self.s_cap:
            return base + self.tau_cap + (x - self.s_cap) / self.cap
        if x <= self.s_td:
            return base + (x / u if u > 1e-9 else m.ramp_delay_s)
        td = m.ramp_delay_s
        if x <= self.s_tf:  # the ramp: a quadratic
            alpha = (1.0 - m.creep_share) * self.dw / (2.0 * self.tf)
            rhs = x - self.s_td
            if abs(alpha) < 1e-12:
                return base + td + rhs / max(u, 1e-9)
            disc = max(u * u + 4.0 * alpha * rhs, 0.0)
            return base + td + (-u + math.sqrt(disc)) / (2.0 * alpha)
        tau = td + self.tf + (x - self.s_tf) / max(self.v_tf, 1e-6)
        for _ in range(8):  # the creep: Newton (s is convex there, so it converges from above)
            v, d, _ = self._raw(tau)
            step = (d - x) / max(v, 1e-6)
            tau -= step
            if abs(step) < 1e-7:
                break
        return base + tau


# ---------------------------------------------------------------- geometry


def _geometry(p: FloatArray, radius: float, model: FlightModel,
              ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Segment lengths ``(k-1,)``, the turn at each point ``(k,)``, the corner tangent length
    ``(k,)`` and the leg lengths switch to switch along the flown path ``(k-1,)``."""
    d = np.diff(p, axis=0)
    seg = np.linalg.norm(d, axis=1)
    k = len(p)
    turn = np.zeros(k)
    cut = np.zeros(k)
    if k >= 3:
        nu, nw = seg[:-1], seg[1:]
        ok = (nu > 1e-3) & (nw > 1e-3)
        cos = np.einsum("ki,ki->k", d[:-1], d[1:]) / np.where(ok, nu * nw, 1.0)
        turn[1:-1] = np.where(ok, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)
        cut[1:-1] = np.minimum(np.minimum(model.corner_cut * radius, nu / 2.0), nw / 2.0)
        # a point reached from within its acceptance radius is no corner: the vehicle never
        # flew the leg into it (e.g. a start a little off the first item)
        turn[1:-1] = np.where(nu > radius, turn[1:-1], 0.0)
    half = turn / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        arc = np.where(turn > 1e-6, cut * turn / np.where(half > 0.0, np.tan(half), 1.0),
                       2.0 * cut)
    back = np.minimum(radius, seg)  # the switch is this far before each point
    legs = seg - back
    if k >= 3:
        legs[1:] += back[:-1] - (2.0 * cut[1:-1] - arc[1:-1])
    return seg, turn, cut, np.maximum(legs, 0.0)


def _planned_exit(seg: FloatArray, turn: FloatArray, radius: float, cruise: FloatArray,
                  model: FlightModel) -> FloatArray:
    """PX4's planned speed at each point (its corner speed, capped by a stop at the point
    after it and the leg's cruise speed); 0 at the last."""
    k = len(turn)
    corner = turn_speed(turn, model.turn_gain * model.accel_m_s2, radius)
    after = np.zeros(k)
    after[:-1] = speed_from_distance(seg, 0.0, model.accel_m_s2, model.jerk_m_s3)
    plan = np.minimum(np.minimum(corner, after), cruise)
    plan[-1] = 0.0
    return np.asarray(plan)


def _steady(speed_m_s: float, model: FlightModel) -> float:
    return min(speed_m_s, model.max_speed_m_s) / (1.0 + model.integrator_leak)


def _b(model: FlightModel) -> float:
    return 4.0 * model.accel_m_s2 * model.accel_m_s2 / model.jerk_m_s3


def _brake_time(v1: float, v2: float, model: FlightModel) -> float:
    """Time PX4's limit takes from ``v1`` down to ``v2`` (closed form of its inverse)."""
    v2 = max(v2, 1e-3)
    v1 = max(v1, v2)
    return (v1 - v2) / model.accel_m_s2 + _b(model) / (2.0 * model.accel_m_s2) * math.log(v1 / v2)


def _brake_distance(v1: float, v2: float, model: FlightModel) -> float:
    """Distance PX4's limit takes from ``v1`` down to ``v2``."""
    v2 = max(v2, 0.0)
    v1 = max(v1, v2)
    return (v1 * v1 + _b(model) * v1 - v2 * v2 - _b(model) * v2) / (2.0 * model.accel_m_s2)


# ---------------------------------------------------------------- the sequential model


def _limit_distance(v: float, v_exit: float, model: FlightModel) -> float:
    """Distance to the item at which PX4's limit allows ``v`` (inverse of
    ``speed_from_distance`` above ``v_exit``)."""
    return (v * v + _b(model) * v - v_exit * v_exit) / (2.0 * model.accel_m_s2)


class _Brake:
    """The vehicle slowing for an item: PX4's limit towards ``v_exit`` with the item
    ``d_off`` beyond the switch, but never below ``v_floor`` (what the vehicle follows)."""

    __slots__ = ("a", "b", "d_off", "floor_from", "j", "v_exit", "v_floor")

    def __init__(self, v_exit: float, d_off: float, v_floor: float, m: FlightModel) -> None:
        self.v_exit, self.d_off, self.v_floor = v_exit, d_off, v_floor
        self.a, self.j, self.b = m.accel_m_s2, m.jerk_m_s3, _b(m)
        self.floor_from = 0.0
        if v_floor > v_exit:
            self.floor_from = max(self._limit_distance(v_floor) - d_off, 0.0)

    def _limit_distance(self, v: float) -> float:
        return (v * v + self.b * v - self.v_exit * self.v_exit) / (2.0 * self.a)

    def speed(self, d: float) -> float:
        """The speed allowed ``d`` before the switch."""
        b, ve = self.b, self.v_exit
        x = d + self.d_off
        v = 0.5 * (-b + math.sqrt(b * b + 4.0 * (2.0 * self.a * (x if x > 0.0 else 0.0)
                                                  + ve * ve)))
        if v < ve:
            v = ve
        return v if v > self.v_floor else self.v_floor

    def time(self, d: float) -> float:
        """Time from ``d`` before the switch to the switch."""
        f = self.floor_from
        vf = max(self.v_floor, 1e-3)
        if d <= f:
            return d / vf
        v1 = self.speed(d)
        v2 = max(self.v_floor, self.speed(f), 1e-3)
        v1 = max(v1, v2)
        return f / vf + (v1 - v2) / self.a + self.b / (2.0 * self.a) * math.log(v1 / v2)

    def distance_at_speed(self, v: float) -> float:
        """Distance before the switch where the limit allows ``v`` (>= the floor's)."""
        return max(self._limit_distance(v) - self.d_off, self.floor_from)


@dataclass(frozen=True)
class _Piece:
    """One leg of the profile: the speed-up ``curve`` from ``t_start`` to ``t_junction``,
    then ``brake`` (None: none) until the switch at ``t_end``."""

    curve: _Curve
    s_start: float
    """Path distance where the leg starts [m]."""
    s_curve0: float
    """The curve's own distance at ``t_start`` [m]."""
    t_start: float
    t_junction: float
    t_end: float
    length: float
    brake: _Brake | None


_Geometry = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def _flight(geo: _Geometry, speed_m_s: float, radius: float, u0: float, first_speed: float,
            model: FlightModel) -> tuple[list[_Piece], list[float], list[float]]:
    """The profile of one path: its legs, the switch times and the switch speeds."""
    seg, turn_a, _, legs_a = geo
    k = len(turn_a)
    cruise = np.full(k, min(speed_m_s, model.max_speed_m_s))
    if k >= 2:
        cruise[1] = min(first_speed, model.max_speed_m_s)
    plan_a = _planned_exit(seg, turn_a, radius, cruise, model)
    plan, turn, legs, cruise_l = plan_a.tolist(), turn_a.tolist(), legs_a.tolist(), cruise.tolist()
    cap = model.steady_speed_limit_m_s
    curve = _Curve(u0, _steady(first_speed, model), cap, 0.0, 0.0, model)
    times, speeds = [0.0], [u0]
    pieces: list[_Piece] = []
    t = 0.0
    s_path = 0.0
    d_off = radius + model.brake_offset_m
    for j in range(1, k):
        length = legs[j - 1]
        s0 = curve.at(t)[1]
        t_free = curve.time_at(s0 + length)
        v_arr = curve.at(t_free)[0]
        v_plan = speed_from_distance_at(d_off, plan[j], model.accel_m_s2, model.jerk_m_s3)
        if v_arr <= v_plan:  # no need to slow down: the speed-up goes on
            pieces.append(_Piece(curve, s_path, s0, t, t_free, t_free, length, None))
            t, v_end, braked = t_free, v_arr, False
        else:
            dip = 1.0 - math.exp(-_brake_time(v_arr, v_plan, model) / model.pass_lag_s)
            brake = _Brake(plan[j], d_off, v_arr - (v_arr - v_plan) * dip, model)
            t_j = _junction(curve, brake, t, t_free, s0, length)
            rest = max(length - (curve.at(t_j)[1] - s0), 0.0)
            t_end = t_j + brake.time(rest)
            pieces.append(_Piece(curve, s_path, s0, t, t_j, t_end, length, brake))
            t, v_end, braked = t_end, brake.speed(0.0), True
        times.append(t)
        speeds.append(v_end)
        s_path += length
        if j < k - 1:
            w_next = _steady(cruise_l[j + 1], model)
            apex = v_end * math.cos(turn[j] / 2.0) ** model.turn_dip
            if braked or apex < v_end - 0.05 or w_next != curve.w:
                hold = model.turn_delay_s_per_rad * turn[j]
                curve = _Curve(apex, w_next, cap, t, hold, model)
    return pieces, times, speeds


def _junction(curve: _Curve, brake: _Brake, lo: float, hi: float, s0: float,
              length: float) -> float:
    """Where the speed-up meets the braking limit: the root in [lo, hi] of the increasing
    ``h(t) = flown(t) + braking distance(v_curve(t)) - length`` (safeguarded Newton)."""
    b, two_a, floor = brake.b, 2.0 * brake.a, brake.floor_from

    def h(t: float) -> tuple[float, float]:
        v, d, a = curve.at(t)
        db = brake.distance_at_speed(v)
        slope = (2.0 * v + b) / two_a if db > floor else 0.0
        return d - s0 + db - length, v + slope * a

    if h(lo)[0] >= 0.0:
        return lo
    t = hi
    for _ in range(40):
        val, der = h(t)
        if val >= 0.0:
            hi = t
        else:
            lo = t
        if hi - lo < 1e-5 or abs(val) < 1e-5:
            break
        t_n = t - val / der if der > 1e-9 else 0.5 * (lo + hi)
        t = t_n if lo < t_n < hi else 0.5 * (lo + hi)
    return t if abs(h(t)[0]) < 1e-4 else hi


def _stop_time(v: float, distance: float) -> float:
    """From the last switch to rest: slowing evenly over the remaining ``distance``."""
    return 2.0 * distance / v if v > 1e-3 else 0.0


# ---------------------------------------------------------------- the timed polyline


def _path_polyline(p3: FloatArray, geo: _Geometry, tol_m: float,
                   ) -> tuple[FloatArray, FloatArray]:
    """The flown path as a polyline (corners as arcs, their chords within ``tol_m``) and the
    path distance of each vertex, measured along the true arcs as the timing is."""
    pts = p3.tolist()
    seg, turn, cut = geo[0].tolist(), geo[1].tolist(), geo[2].tolist()
    verts: list[list[float]] = [pts[0]]
    dist: list[float] = [0.0]
    s_wp = 0.0  # path distance at the waypoint j of the plain polyline, less the arcs' savings
    for j in range(1, len(pts) - 1):
        s_wp += seg[j - 1]
        if cut[j] <= 1e-6 or turn[j] <= 1e-6:
            verts.append(pts[j])
            dist.append(s_wp)
            continue
        (x0, y0, _), (x1, y1, z), (x2, y2, _) = pts[j - 1], pts[j], pts[j + 1]
        uix, uiy = (x1 - x0) / seg[j - 1], (y1 - y0) / seg[j - 1]
        uox, uoy = (x2 - x1) / seg[j], (y2 - y1) / seg[j]
        ax, ay = x1 - cut[j] * uix, y1 - cut[j] * uiy
        r = cut[j] / math.tan(turn[j] / 2.0)
        arc = r * turn[j]
        step = 2.0 * math.acos(max(-1.0, 1.0 - tol_m / r)) if r > tol_m else turn[j]
        nseg = max(1, math.ceil(turn[j] / max(step, 1e-3)))
        sign = 1.0 if uix * uoy - uiy * uox > 0.0 else -1.0  # left turn: centre on the left
        cx, cy = ax - sign * r * uiy, ay + sign * r * uix
        start = math.atan2(ay - cy, ax - cx)
        s_a = s_wp - cut[j]
        for i in range(nseg + 1):
            ang = start + sign * turn[j] * i / nseg
            verts.append([cx + r * math.cos(ang), cy + r * math.sin(ang), z])
            dist.append(s_a + arc * i / nseg)
        s_wp = s_a + arc - cut[j]  # as if the arc's end were cut[j] past the waypoint
    s_wp += seg[-1]
    verts.append(pts[-1])
    dist.append(s_wp)
    return np.array(verts), np.maximum.accumulate(np.array(dist))


def _piece_samples(pc: _Piece, tol_m: float, ts: list[float], ss: list[float]) -> None:
    """Append (time, path distance) samples along one leg to ``ts``, ``ss``: steps of
    ``a * dt**2 / 8 <= tol_m`` (the error of linear interpolation at acceleration ``a``)."""
    c = pc.curve
    m = c.m
    s_start, length, s_c0 = pc.s_start, pc.length, pc.s_curve0
    tol8 = 8.0 * tol_m
    t, t_j = pc.t_start, pc.t_junction
    grid = [t]
    # the speed-up: uniform steps on the ramp (constant acceleration), growing ones in the
    # creep (its acceleration decays), none while holding or at the cap (constant speed)
    t_ramp = c.t0 + c.hold + m.ramp_delay_s
    t_creep = t_ramp + c.tf
    t_cap = c.t0 + c.hold + c.tau_cap
    if t_j > t_ramp and t < t_creep:
        lo, hi = max(t, t_ramp), min(t_j, t_creep, t_cap)
        a_r = abs((1.0 - m.creep_share) * c.dw / c.tf)
        if hi > lo:
            n = math.ceil((hi - lo) / math.sqrt(tol8 / max(a_r, 1e-4)))
            grid += [lo + (hi - lo) * i / n for i in range(n + 1)]
    if t_j > t_creep and t < t_cap:
        x = max(t, t_creep)
        a0 = abs(m.creep_share * c.dw / m.creep_time_s)
        inv = 1.0 / m.creep_time_s
        end = min(t_j, t_cap)
        while x < end:
            grid.append(x)
            x += math.sqrt(tol8 / max(a0 * math.exp(-(x - t_creep) * inv), 1e-4))
    if t < t_cap < t_j:
        grid.append(t_cap)  # the speed-up ends at the tilt limit: a kink in the speed
    grid.append(t_j)
    grid.sort()
    for x in grid:
        if x < t - 1e-9 or x > t_j + 1e-9:
            continue
        d = c.at(x)[1] - s_c0
        ts.append(x)
        ss.append(s_start + (0.0 if d < 0.0 else (length if d > length else d)))
    br = pc.brake
    if br is None or pc.t_end <= t_j + 1e-9:
        return
    rest = length - (c.at(t_j)[1] - s_c0)
    rest = rest if rest > 0.0 else 0.0
    v = br.speed(rest)
    v_low = br.speed(0.0)
    two_a, b = 2.0 * br.a, br.b
    while v > v_low + 1e-6:  # PX4's limit slows at v 2a / (2v + b); step at the slowest rate
        lower = max(v - math.sqrt(tol8 * max(v * two_a / (2.0 * v + b), 0.05)), v_low)
        v = max(v - 0.9 * math.sqrt(tol8 * max(lower * two_a / (2.0 * lower + b), 0.05)), v_low)
        dd = min(br.distance_at_speed(v) if v > v_low + 1e-6 else br.floor_from, rest)
        ts.append(pc.t_end - br.time(dd))
        ss.append(s_start + length - dd)
    ts.append(pc.t_end)
    ss.append(s_start + length)


def predict(points: ArrayLike, speed_m_s: float, accept_radius_m: float = 2.0,
            start_velocity: ArrayLike | None = None, model: FlightModel = DEFAULT_MODEL,
            first_leg_speed_m_s: float | None = None, tol_m: float = 0.3) -> Prediction:
    """How PX4 flies a mission: when it reaches each item, and where it is when.

    Args:
        points: ``(k, 3)`` (or ``(k, 2)``) ENU points [m]: point 0 is where the vehicle is at
            the start command, the others the mission's items in order (one item at the
            vehicle's position is reached at once).
        speed_m_s: every item's speed [m/s].
        accept_radius_m: every item's acceptance radius [m].
        start_velocity: the vehicle's horizontal velocity at the start ``(2,)`` [m/s]; None:
            from a hover.
        model: the flight model.
        first_leg_speed_m_s: the speed PX4 flies the first leg at (None: the item speed; see
            the module's docstring).
        tol_m: how far linear interpolation of the timed polyline may stray from the model's
            continuous profile [m].

    Returns:
        The :class:`Prediction`, times since the start command.
    """
    p3 = np.asarray(points, dtype=np.float64)
    if p3.ndim != 2 or p3.shape[0] < 1 or p3.shape[1] not in (2, 3):
        raise ValueError(f"points must be (k, 2) or (k, 3), got shape {p3.shape}")
    if p3.shape[1] == 2:
        p3 = np.column_stack((p3, np.zeros(len(p3))))
    if not (speed_m_s > 0.0 and accept_radius_m >= 0.0):
        raise ValueError("speed_m_s must be > 0 and accept_radius_m >= 0")
    first = speed_m_s if first_leg_speed_m_s is None else first_leg_speed_m_s
    u0 = _start_speed(p3[:, :2], start_velocity)
    geo = _geometry(p3[:, :2], accept_radius_m, model)
    pieces, times, speeds = _flight(geo, speed_m_s, accept_radius_m, u0, first, model)
    k = len(p3)
    if k == 1:
        t = np.array([0.0])
        return Prediction(t, 0.0, t, p3.copy(), np.array([u0]))
    # the error budget: 0.4 of it for the chords of the arcs, 0.6 for sampling the profile
    poly, s_poly = _path_polyline(p3, geo, 0.4 * tol_m)
    tol_t = 0.6 * tol_m
    ts: list[float] = []
    ss: list[float] = []
    for pc in pieces:
        _piece_samples(pc, tol_t, ts, ss)
    # after the last switch: slow down to rest at the last item
    s_end = float(s_poly[-1])
    rest = min(accept_radius_m, float(np.linalg.norm(p3[-1, :2] - p3[-2, :2])))
    v_last = speeds[-1]
    stop = times[-1] + _stop_time(v_last, rest)
    n_stop = max(1, math.ceil((stop - times[-1]) / math.sqrt(8.0 * tol_t / max(
        v_last / max(stop - times[-1], 1e-6), 1e-4))))
    for i in range(1, n_stop + 1):
        x = i / n_stop
        ts.append(times[-1] + x * (stop - times[-1]))
        ss.append(ss[-1] * 0.0 + (s_end - rest) + rest * (2.0 * x - x * x))
    t_arr = np.array(ts)
    s_arr = np.array(ss)
    keep = np.concatenate(([True], np.diff(t_arr) > 1e-9))
    t_arr, s_arr = t_arr[keep], np.maximum.accumulate(s_arr[keep])
    # the geometric vertices of the path, at the times the profile passes them
    inner = (s_poly > s_arr[0]) & (s_poly < s_arr[-1])
    t_geo = np.interp(s_poly[inner], s_arr, t_arr)
    t_all = np.union1d(t_arr, t_geo)
    s_all = np.interp(t_all, t_arr, s_arr)
    pts = np.column_stack([np.interp(s_all, s_poly, poly[:, i]) for i in range(3)])
    return Prediction(np.array(times), float(stop), t_all, pts, np.array([*speeds[:-1], 0.0]))


def _start_speed(p: FloatArray, start_velocity: ArrayLike | None) -> float:
    """The start velocity's part along the first leg (a hover: 0)."""
    if start_velocity is None:
        return 0.0
    v = np.asarray(start_velocity, dtype=np.float64)[:2]
    if len(p) < 2:
        return float(np.linalg.norm(v))
    d = p[1] - p[0]
    nd = float(np.linalg.norm(d))
    if nd < 1e-6:
        return float(np.linalg.norm(v))
    return max(float(v @ d) / nd, 0.0)
