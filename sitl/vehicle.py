"""One simulated PX4-like vehicle on a UDP MAVLink link: ``swarmplan-vehicle`` / ``Vehicle``.

The vehicle sends to ``--port`` (PX4 SITL instance i: 14540+i, MAV_SYS_ID i+1) and answers
whichever address talks to it. Its simulated clock is ``speedup * (wall - epoch)``; with a common
``--clock-epoch`` several vehicles share one clock, so their ``--track`` rows line up.

In-process use (tests)::

    async with Vehicle(VehicleConfig(target=("127.0.0.1", port))) as v:
        v.reject_next_upload()        # fault knobs: silence(), timeout_next_upload(),
        ...                           # set_gps(), set_battery()

Out of process, the same knobs are text commands on ``--control-port`` (see ``control``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from dataclasses import dataclass, replace
from types import TracebackType
from typing import Any

from sitl import flight
from sitl.codec import Codec, mavlink
from sitl.commands import Command, dispatch
from sitl.flight import FlightConfig, FlightState
from sitl.geo import Origin
from sitl.mission import MissionItem, to_plan
from sitl.mission_protocol import Address, MissionProtocol, Peer, Reply
from sitl.params import ParamStore
from sitl.telemetry import (
    DEFAULT_RATES_HZ,
    WALL_CAP_DEFAULT_HZ,
    WALL_CAP_HZ,
    Telemetry,
    TelemetryContext,
)
from sitl.track import TrackWriter

__all__ = ["Vehicle", "VehicleConfig"]

M = mavlink
log = logging.getLogger("sitl.vehicle")

STEP_S = 0.05
"""Integration step of the simulated clock [s]; all vehicles step on the same grid."""
MAX_CATCH_UP_STEPS = 200
"""After a stall (SIGSTOP, overload) at most this many steps (or 4 ticks' worth, if more) are
replayed; the rest of the gap is skipped with the vehicle frozen in place."""
TRACK_EVERY = 2
"""A track row every TRACK_EVERY steps: 10 rows per simulated second."""
PEER_TTL_S = 5.0
"""Telemetry also goes to every address heard within this time [s, wall]."""
REACHED_REPEATS = 11
"""PX4 sends MISSION_ITEM_REACHED 11 times at 1 Hz unless a newer one replaces it."""
_COMPID = 1
"""MAV_COMP_ID_AUTOPILOT1: the component PX4 answers from."""


@dataclass(frozen=True)
class VehicleConfig:
    """How one vehicle is set up."""

    sysid: int = 1
    """MAV_SYS_ID."""
    target: Address = ("127.0.0.1", 14540)
    """Where telemetry goes before (and besides) any client talks to the vehicle."""
    bind: Address = ("127.0.0.1", 0)
    """Local address; port 0 lets the OS choose."""
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    """Boot position: lat [deg], lon [deg], alt AMSL [m]."""
    speedup: float = 1.0
    """Simulated seconds per wall second."""
    clock_epoch: float | None = None
    """Wall time (Unix) where the shared simulated clock is 0; None: now."""
    track_path: str | None = None
    """Append ground truth here."""
    uav: str = ""
    """Name in the track's uav column; default ``uav<sysid>``."""
    battery_pct: float = 100.0
    """Initial charge [%]."""
    tick_s: float = 0.05
    """Wall period of the loop at 1x; shorter (down to 20 ms) when sped up [s]."""
    mission_timeout_s: float = 5.0
    """Drop a stalled mission transfer after this long, as PX4 does [s, wall]."""

    def __post_init__(self) -> None:
        if not (self.speedup > 0 and math.isfinite(self.speedup)):
            raise ValueError(f"speedup: must be a positive number, got {self.speedup}")
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid: must be 1..255, got {self.sysid}")
        if not 0 <= self.battery_pct <= 100:
            raise ValueError(f"battery_pct: must be 0..100, got {self.battery_pct}")
        if not self.tick_s > 0 or not self.mission_timeout_s > 0:
            raise ValueError("tick_s and mission_timeout_s: must be positive")


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, vehicle: Vehicle) -> None:
        self._vehicle = vehicle

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self._vehicle._on_datagram(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable: nobody listens
        log.debug("udp error: %s", exc)


class _Stream:
    """One periodic message: its interval on the simulated clock, floored by a wall-rate cap."""

    __slots__ = ("interval_s", "min_interval_s", "next_s")

    def __init__(self, rate_hz: float, start_s: float, min_interval_s: float) -> None:
        self.min_interval_s = min_interval_s
        self.next_s = start_s
        self.interval_s = math.inf
        self.set_rate(rate_hz)

    def set_rate(self, rate_hz: float) -> None:
        self.interval_s = max(1.0 / rate_hz, self.min_interval_s) if rate_hz > 0 else math.inf


class Vehicle:
    """The simulated vehicle: flight model, MAVLink link, telemetry streams, fault knobs."""

    def __init__(self, config: VehicleConfig) -> None:
        self.config = config
        self.origin = Origin(*config.home)
        self.codec = Codec(config.sysid, _COMPID)
        self.params = ParamStore(config.sysid)
        self._epoch = config.clock_epoch if config.clock_epoch is not None else time.time()
        self._n = math.floor(self._sim_time(time.time()) / STEP_S)
        t0 = self._n * STEP_S
        cfg = self.params.apply(FlightConfig())
        self._state = FlightState(t_s=t0, config=cfg, speed_m_s=cfg.cruise_speed_m_s,
                                  battery_pct=config.battery_pct)
        self.telemetry = Telemetry(TelemetryContext(self.origin, config.sysid, t0), self.codec.mav)
        self.mission = MissionProtocol(self.codec.mav, config.sysid, self._on_mission_change,
                                       lambda: self._state.current_seq,
                                       timeout_s=config.mission_timeout_s)
        self._streams = {
            mid: _Stream(hz, t0, config.speedup / WALL_CAP_HZ.get(mid, WALL_CAP_DEFAULT_HZ))
            for mid, hz in DEFAULT_RATES_HZ.items()
        }
        self._peers: dict[Address, float] = {}
        self._transport: asyncio.DatagramTransport | None = None
        self._task: asyncio.Task[None] | None = None
        self._running = False
        self._silent_until = 0.0
        self._reached_seen = 0
        self._reached_new: list[int] = []
        """Items reached since the last send (several may fall into one tick when sped up)."""
        self._reached_seq = -1
        self._reached_left = 0
        self._reached_next_s = 0.0
        self._last_current: tuple[int, ...] = ()
        self._track = TrackWriter(config.track_path, config.uav or f"uav{config.sysid}") if (
            config.track_path) else None
        self._last_flush = 0.0
        self._last_summary: tuple[object, ...] = ()
        self._period_s = min(config.tick_s, max(0.02, config.tick_s / config.speedup))
        """Wall period of the loop: 50 ms at 1x, down to 20 ms when sped up [s]."""
        self._max_catch_up = max(MAX_CATCH_UP_STEPS,
                                 math.ceil(4 * self._period_s * config.speedup / STEP_S))
        self.dropped = 0
        """Messages ignored: not for us, unknown, or malformed."""

    # ------------------------------------------------------------ public API

    @property
    def state(self) -> FlightState:
        """The current flight state (immutable snapshot)."""
        return self._state

    @property
    def local_port(self) -> int:
        """The UDP port the vehicle sends from and listens on (after start)."""
        if self._transport is None:
            raise RuntimeError("vehicle not started")
        return int(self._transport.get_extra_info("sockname")[1])

    def sim_time(self) -> float:
        """Simulated time on the shared clock now [s]."""
        return self._sim_time(time.time())

    def silence(self, seconds: float) -> None:
        """Fault: send nothing and ignore everything for ``seconds`` of wall time."""
        self._silent_until = time.monotonic() + seconds

    def reject_next_upload(self, code: int = M.MAV_MISSION_ERROR) -> None:
        """Fault: answer the next MISSION_COUNT with MISSION_ACK ``code``."""
        self.mission.reject_next_code = code

    def timeout_next_upload(self) -> None:
        """Fault: leave the next mission upload (with its retries) unanswered."""
        self.mission.timeout_next = True

    def set_gps(self, ok: bool) -> None:
        """Fault: lose (False) or regain (True) the GPS fix."""
        self._state = flight.set_gps(self._state, ok)

    def set_battery(self, pct: float) -> None:
        """Fault: set the remaining battery charge [%]."""
        self._state = flight.set_battery(self._state, pct)

    def set_speed_factor(self, factor: float) -> None:
        """Fault: the airframe flies ``factor`` times its commanded speed (e.g. 0.85, 1.10)."""
        self._state = flight.set_disturbance(
            self._state, replace(self._state.disturbance, speed_factor=factor))

    def set_wind(self, speed_m_s: float, from_deg: float) -> None:
        """Fault: a steady wind of ``speed_m_s`` blowing from ``from_deg`` (clockwise from
        north, as meteorologists give it)."""
        if not (speed_m_s >= 0.0 and math.isfinite(speed_m_s) and math.isfinite(from_deg)):
            raise ValueError(f"wind: expected a speed >= 0 and a heading, got {speed_m_s}, "
                             f"{from_deg}")
        towards = math.radians(from_deg + 180.0)
        self._state = flight.set_disturbance(self._state, replace(
            self._state.disturbance, wind_east_m_s=speed_m_s * math.sin(towards),
            wind_north_m_s=speed_m_s * math.cos(towards)))

    def place(self, east_m: float, north_m: float, up_m: float) -> None:
        """Test knob: put the vehicle, armed, hovering in HOLD at a point (its controller at
        rest), as if it had flown there."""
        self._state = flight.place(self._state, (east_m, north_m, up_m))

    def control(self, line: str) -> str:
        """Apply a text fault command; returns ``ok`` or an error naming the usage.

        Commands: ``silence SECONDS``, ``reject-upload [MAV_MISSION_RESULT]``,
        ``timeout-upload``, ``gps lost|ok``, ``battery PCT``, ``speed-factor F``,
        ``wind SPEED_M_S FROM_DEG``, ``place EAST_M NORTH_M UP_M``, ``status``.
        """
        words = line.split()
        try:
            if words[:1] == ["silence"] and len(words) == 2:
                self.silence(float(words[1]))
            elif words[:1] == ["reject-upload"] and len(words) <= 2:
                self.reject_next_upload(int(words[1]) if len(words) == 2 else M.MAV_MISSION_ERROR)
            elif words == ["timeout-upload"]:
                self.timeout_next_upload()
            elif words[:1] == ["gps"] and len(words) == 2 and words[1] in ("lost", "ok"):
                self.set_gps(words[1] == "ok")
            elif words[:1] == ["battery"] and len(words) == 2:
                self.set_battery(float(words[1]))
            elif words[:1] == ["speed-factor"] and len(words) == 2:
                self.set_speed_factor(float(words[1]))
            elif words[:1] == ["wind"] and len(words) == 3:
                self.set_wind(float(words[1]), float(words[2]))
            elif words[:1] == ["place"] and len(words) == 4:
                self.place(float(words[1]), float(words[2]), float(words[3]))
            elif words == ["status"]:
                s = self._state
                d = s.disturbance
                return (f"mode={s.mode.name} armed={int(s.armed)} landed={s.landed.name} "
                        f"mission={s.mission_state.name} seq={s.current_seq} "
                        f"up_m={s.body.up_m:.1f} battery={s.battery_pct:.0f} t_s={s.t_s:.2f} "
                        f"started_t_s={s.started_at_s:.2f} "
                        f"east_m={s.body.east_m:.2f} north_m={s.body.north_m:.2f} "
                        f"speed_factor={d.speed_factor:g} "
                        f"wind_m_s={math.hypot(d.wind_east_m_s, d.wind_north_m_s):g}")
            else:
                raise ValueError(line)
        except ValueError:
            return ("error: expected one of: silence SECONDS | reject-upload [CODE] | "
                    "timeout-upload | gps lost|ok | battery PCT | speed-factor F | "
                    "wind SPEED_M_S FROM_DEG | place EAST_M NORTH_M UP_M | status")
        return "ok"

    async def start(self) -> None:
        """Open the socket and start the loop."""
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Udp(self), local_addr=self.config.bind
        )
        self._transport = transport
        self._running = True
        self._task = asyncio.create_task(self._run(), name=f"vehicle-{self.config.sysid}")
        log.info("vehicle sysid %d on udp %d -> %s:%d", self.config.sysid, self.local_port,
                 *self.config.target)

    async def stop(self) -> None:
        """Stop the loop, close the socket and the track file."""
        self._running = False
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        if self._track is not None:
            self._track.close()
            self._track = None

    async def __aenter__(self) -> Vehicle:
        await self.start()
        return self

    async def __aexit__(self, et: type[BaseException] | None, e: BaseException | None,
                        tb: TracebackType | None) -> None:
        await self.stop()

    async def wait(self) -> None:
        """Run until cancelled or stopped."""
        if self._task is not None:
            await self._task

    # ------------------------------------------------------------ loop

    def _sim_time(self, wall_s: float) -> float:
        return self.config.speedup * (wall_s - self._epoch)

    async def _run(self) -> None:
        period = self._period_s
        while self._running:
            try:
                self._tick(time.time())
            except Exception:  # keep flying: one bad tick must not kill the vehicle
                log.exception("vehicle tick failed")
            await asyncio.sleep(period)

    def _tick(self, wall_s: float) -> None:
        n_target = math.floor(self._sim_time(wall_s) / STEP_S)
        if n_target - self._n > self._max_catch_up:
            # the process was suspended: the vehicle froze in place; resume on the shared clock
            self._n = n_target - self._max_catch_up
            self._state = replace(self._state, t_s=self._n * STEP_S)
        while self._n < n_target:
            self._n += 1
            self._state = flight.step(self._state, STEP_S)
            if self._state.reached_count != self._reached_seen:
                self._reached_seen = self._state.reached_count
                self._reached_new.append(self._state.reached_seq)
            if self._track is not None and self._n % TRACK_EVERY == 0:
                b = self._state.body
                lat, lon, alt = self.origin.to_geodetic(b.east_m, b.north_m, b.up_m)
                self._track.add(self._n * STEP_S, lat, lon, alt)
        self._log_changes()
        mono = time.monotonic()
        if self._track is not None and mono - self._last_flush >= 0.5:
            self._track.flush()
            self._last_flush = mono
        for r in self.mission.tick(mono):
            self._send_reply(r)
        if mono < self._silent_until:
            return
        t = self._state.t_s
        self._send_events(t)  # first: PX4 sends MISSION_ITEM_REACHED before MISSION_CURRENT
        for mid, st in self._streams.items():
            if t >= st.next_s:
                st.next_s = max(st.next_s + st.interval_s, t + 0.5 * st.interval_s)
                self._send_built(mid)

    def _log_changes(self) -> None:
        """One INFO line per change of mode, arming, landed or mission state (the vehicle log)."""
        s = self._state
        summary = (s.mode, s.armed, s.landed, s.mission_state, s.current_seq, s.mission_id)
        if summary != self._last_summary:
            self._last_summary = summary
            log.info("sysid %d t=%.1f mode=%s armed=%d landed=%s mission=%s seq=%d id=%08x "
                     "pos=(%.1f, %.1f, %.1f)", self.config.sysid, s.t_s, s.mode.name,
                     s.armed, s.landed.name, s.mission_state.name, s.current_seq, s.mission_id,
                     s.body.east_m, s.body.north_m, s.body.up_m)

    def _send_events(self, t: float) -> None:
        s = self._state
        if self._reached_new:
            for seq in self._reached_new[:-1]:  # passed within this tick: reported once each
                self._send(self.codec.mav.mission_item_reached_encode(seq))
            self._reached_seq = self._reached_new[-1]
            self._reached_new.clear()
            self._reached_left = REACHED_REPEATS
            self._reached_next_s = t
        if self._reached_left > 0 and t >= self._reached_next_s and self._reached_seq >= 0:
            self._reached_left -= 1
            self._reached_next_s = t + 1.0
            self._send(self.codec.mav.mission_item_reached_encode(self._reached_seq))
        key = (s.current_seq, len(s.plan), int(s.mission_state), int(s.mode), s.mission_id)
        if key != self._last_current:
            self._send_built(M.MAVLINK_MSG_ID_MISSION_CURRENT)

    # ------------------------------------------------------------ sending

    def _targets(self) -> list[Address]:
        now = time.monotonic()
        out = [self.config.target]
        out += [a for a, seen in self._peers.items() if now - seen < PEER_TTL_S and a not in out]
        return out

    def _send(self, msg: Any, addr: Address | None = None, opaque_id: int | None = None) -> None:
        if self._transport is None or time.monotonic() < self._silent_until:
            return
        buf = self.codec.pack(msg, opaque_id)
        for a in [addr] if addr is not None else self._targets():
            self._transport.sendto(buf, a)

    def _send_reply(self, r: Reply) -> None:
        self._send(r.msg, r.addr, r.opaque_id)

    def _send_built(self, msg_id: int, addr: Address | None = None) -> None:
        s = self._state
        msg = self.telemetry.build(msg_id, s)
        if msg is None:
            return
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            self._last_current = (s.current_seq, len(s.plan), int(s.mission_state),
                                  int(s.mode), s.mission_id)
            self._send(msg, addr, s.mission_id)
        else:
            self._send(msg, addr)

    # ------------------------------------------------------------ receiving

    def _on_datagram(self, data: bytes, addr: Address) -> None:
        now = time.monotonic()
        if now < self._silent_until:
            return
        for msg in self.codec.decode(data):
            if msg.get_srcSystem() == self.config.sysid and msg.get_srcComponent() == _COMPID:
                continue  # our own echo
            self._peers[addr] = now
            peer = Peer(addr, msg.get_srcSystem(), msg.get_srcComponent())
            try:
                self._on_message(msg, peer, now)
            except Exception:  # a hostile message must never stop the vehicle
                self.dropped += 1
                log.exception("message %s failed", msg.get_type())

    def _on_message(self, msg: Any, peer: Peer, now: float) -> None:
        mid = msg.get_msgId()
        if mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            self._on_command(msg, peer)
        elif mid == M.MAVLINK_MSG_ID_MISSION_SET_CURRENT:
            if msg.target_system == self.config.sysid:
                self._state, ok = flight.set_current(self._state, msg.seq)
                if ok:
                    self._send_built(M.MAVLINK_MSG_ID_MISSION_CURRENT)
        elif mid in (M.MAVLINK_MSG_ID_PARAM_REQUEST_READ, M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
                     M.MAVLINK_MSG_ID_PARAM_SET):
            self._on_param(msg, peer)
        elif mid == M.MAVLINK_MSG_ID_PING:
            if msg.target_system == 0:
                self._send(self.codec.mav.ping_encode(msg.time_usec, msg.seq, peer.sysid,
                                                      peer.compid), peer.addr)
        elif mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            pass
        else:
            replies = self.mission.handle(msg, peer, now)
            for r in replies:
                self._send_reply(r)

    def _on_command(self, msg: Any, peer: Peer) -> None:
        if msg.target_system != self.config.sysid or msg.target_component not in (0, _COMPID):
            self.dropped += 1
            return
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_INT:
            p += [msg.x * 1e-7, msg.y * 1e-7, msg.z]
        else:
            p += [msg.param5, msg.param6, msg.param7]
        cmd = Command(msg.command, (p[0], p[1], p[2], p[3], p[4], p[5], p[6]))
        out = dispatch(self._state, cmd, self.origin)
        self._state = out.state
        for mid in out.send_now:
            self._send_built(mid, peer.addr)
        if out.interval is not None:
            self._set_interval(*out.interval)
        for r in out.results:
            ack = self.codec.mav.command_ack_encode(msg.command, int(r), 0, 0, peer.sysid,
                                                    peer.compid)
            self._send(ack, peer.addr)
        if out.current_changed:
            self._send_events(self._state.t_s)

    def _set_interval(self, msg_id: int, interval_us: float) -> None:
        st = self._streams[msg_id]
        if interval_us < 0:
            st.set_rate(0.0)
        elif interval_us == 0:
            st.set_rate(DEFAULT_RATES_HZ[msg_id])
        else:
            st.set_rate(1e6 / interval_us)
        st.next_s = self._state.t_s + min(st.interval_s, 1.0)

    def _on_param(self, msg: Any, peer: Peer) -> None:
        if msg.target_system != self.config.sysid:
            return
        mid = msg.get_msgId()
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            names = list(self.params.names)
        else:
            name = msg.param_id
            if isinstance(name, bytes):
                name = name.decode(errors="replace")
            name = name.rstrip("\x00")
            if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ and msg.param_index >= 0:
                name = self.params.name_at(msg.param_index) or ""
            if mid == M.MAVLINK_MSG_ID_PARAM_SET:
                if not self.params.set(name, msg.param_value):
                    return
                self._state = replace(self._state, config=self.params.apply(self._state.config))
            names = [name]
        for name in names:
            got = self.params.get(name)
            if got is None:
                continue  # PX4 stays silent on unknown names
            value, ptype, index = got
            self._send(self.codec.mav.param_value_encode(
                name.encode(), value, ptype, len(self.params), index), peer.addr)

    def _on_mission_change(self, mission_type: int, items: tuple[MissionItem, ...]) -> None:
        if mission_type != M.MAV_MISSION_TYPE_MISSION:
            return
        plan = to_plan(items, self.origin)
        self._state = flight.load_mission(self._state, plan, self.mission.crc(mission_type))
        self._reached_left = 0  # the old mission's repeats stop, as on PX4
        self._reached_new.clear()
        self._reached_seen = self._state.reached_count


if __name__ == "__main__":  # ``python -m sitl.vehicle``: the command line lives in sitl.cli
    import runpy

    runpy.run_module("sitl.cli", run_name="__main__", alter_sys=True)
