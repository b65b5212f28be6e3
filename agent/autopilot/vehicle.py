"""The MAVSDK adapter: the one module that imports ``mavsdk``.

One :class:`Vehicle` owns one ``Mavsdk`` instance and one autopilot on one connection. It

- connects with a deadline and waits for health (global position, home, armable);
- routes MAVSDK's C++ log into ``logging`` (``agent.autopilot.vehicle.mavsdk``) instead of stdout;
- keeps ONE subscription per telemetry stream (position, velocity, mission progress, flight mode,
  battery, armed, in-air, health, home, connection state, heartbeat) and folds every sample into a
  small frozen :class:`VehicleState`, fanned out to any number of waiters (:meth:`Vehicle.updates`,
  :meth:`Vehicle.wait_for`);
- asks the vehicle for only the telemetry the agent uses: the position stream at
  ``position_rate_hz`` in flight and ``idle_position_rate_hz`` while idle (:meth:`set_idle`;
  waiting, holding, arrived), and 1 Hz for the streams nobody reads (attitude, GPS raw, local
  position). MAVLink parsing and a Python callback per sample were most of an idle agent's CPU.
  The rates are asked again when the link returns (a rebooted autopilot forgets them);
- watches the link: ``link_ok`` is MAVSDK's connection state AND a fresh autopilot heartbeat
  (age <= ``link_timeout_s``). Nothing is torn down on loss: MAVSDK keeps the system and its
  subscriptions, so when heartbeats return the same streams resume and ``link_ok`` turns true;
- uploads only an :class:`agent.autopilot.safety_gate.ApprovedMission`, building MissionItems
  with keyword arguments only, retrying with back-off while MAVSDK answers BUSY;
- makes every upload distinct (a per-upload nonce of a few millimetres on the last item's
  acceptance radius), because PX4 keeps its current index when the mission's CRC is unchanged;
- arms and starts (PX4 takes off by itself to the first item's altitude), replaces the mission in
  flight (PX4 flies the new item 0 at once; verified, and forced with set-current if not), holds,
  returns to launch, and on close does what the configuration says (continue, hold, rtl).

Every remote call runs under ``asyncio.timeout`` and ends in a named outcome: success, or one of
:class:`agent.errors.VehicleError`'s subclasses (VehicleTimeout, ConnectTimeout, HealthTimeout,
LinkLost, UploadRefused, CommandDenied).

MAVSDK's asyncio API runs blocking C calls in the default executor; a call abandoned at its
deadline may finish later in its thread, so uploads are cancelled explicitly on timeout.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any, Literal, TypeVar

import mavsdk
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError, ActionResult
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.mission import (
    MissionAsync,
    MissionError,
    MissionItem,
    MissionPlan,
    MissionResult,
)
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError, ParamResult
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync, TelemetryError, TelemetryResult

from agent.autopilot.mission_items import MissionItemSpec
from agent.autopilot.safety_gate import ApprovedMission
from agent.autopilot.state import (
    UploadReport,
    VehicleState,
    battery_changes,
    health_changes,
    home_changes,
    position_changes,
    velocity_changes,
)
from agent.errors import (
    CommandDenied,
    ConnectFailed,
    ConnectTimeout,
    HealthTimeout,
    LinkLost,
    UploadRefused,
    VehicleError,
    VehicleTimeout,
)

__all__ = [
    "OnShutdown",
    "UploadReport",
    "Vehicle",
    "VehicleState",
]

log = logging.getLogger("agent.autopilot.vehicle")
_core_log = logging.getLogger("agent.autopilot.vehicle.mavsdk")

T = TypeVar("T")

OnShutdown = Literal["continue", "hold", "rtl"]
"""What the vehicle does when the agent shuts down (config ``agent.on_shutdown``)."""

_NONCE_STEP_M = 0.001
_NONCE_CYCLE = 32
_BUSY_FIRST_BACKOFF_S = 0.05
_BUSY_MAX_BACKOFF_S = 0.4
_STALLED_BACKOFF_S = 2.5
"""Pause after a transfer timed out with the link up: a vehicle drops a stalled transfer after
a protocol timeout (PX4: 5 s after it began); retrying at once would meet it still open."""
_WATCHDOG_PERIOD_S = 0.5
_UNUSED_STREAM_RATE_HZ = 1.0
"""Rate asked for the streams the agent does not read: PX4 sends ATTITUDE at 100 Hz and
ATTITUDE_QUATERNION at 50 Hz on an onboard link, each message parsed by MAVSDK [Hz]."""
_UNUSED_STREAMS = ("attitude_euler", "attitude_quaternion", "raw_gps", "position_velocity_ned")
_RESTART_BACKOFF_S = 0.5

_LINK_RESULTS_MISSION = {MissionResult.NO_SYSTEM}
# Per plugin (their IntEnums share integer values, so never mix them in one set): the results
# that mean "no link", and the one that means "no answer in time".
_RESULTS: dict[type, tuple[frozenset[Any], Any]] = {
    ActionError: (
        frozenset({ActionResult.NO_SYSTEM, ActionResult.CONNECTION_ERROR}),
        ActionResult.TIMEOUT,
    ),
    TelemetryError: (
        frozenset({TelemetryResult.NO_SYSTEM, TelemetryResult.CONNECTION_ERROR}),
        TelemetryResult.TIMEOUT,
    ),
    ParamError: (
        frozenset({ParamResult.NO_SYSTEM, ParamResult.CONNECTION_ERROR}),
        ParamResult.TIMEOUT,
    ),
}


_SETTLE_S = 0.2
_NATIVE_DRAIN_S = 5.0
"""How long ``close`` lets native calls that outlived their deadline finish before it releases
MAVSDK: its own command timeouts end them within about 3 s (measured: an unanswered PARAM_SET
returns TIMEOUT after 3.0 s)."""
"""Pause before destroying a MAVSDK instance whose wait just ended [s]."""

_LEVELS = {
    mavsdk.LogLevel.DEBUG: logging.DEBUG,
    mavsdk.LogLevel.INFO: logging.INFO,
    mavsdk.LogLevel.WARN: logging.WARNING,
    mavsdk.LogLevel.ERROR: logging.ERROR,
}
_log_bridge_installed = False


def _route_core_log(level: Any, message: str, file: str | None, line: int) -> bool:
    # Runs on a MAVSDK thread; logging is thread-safe. True: MAVSDK prints nothing itself.
    _core_log.log(_LEVELS.get(level, logging.INFO), "%s", message)
    return True


def _install_log_bridge() -> None:
    global _log_bridge_installed
    if not _log_bridge_installed:
        mavsdk.log_subscribe(_route_core_log)
        _log_bridge_installed = True


def _to_mavsdk_plan(items: tuple[MissionItemSpec, ...], nonce: int) -> Any:
    """A MissionPlan from specs, keyword arguments only; ``nonce`` makes the CRC distinct."""
    last = len(items) - 1
    return MissionPlan(
        mission_items=[
            MissionItem(
                latitude_deg=it.latitude_deg,
                longitude_deg=it.longitude_deg,
                relative_altitude_m=it.relative_altitude_m,
                speed_m_s=it.speed_m_s,
                is_fly_through=it.is_fly_through,
                acceptance_radius_m=it.acceptance_radius_m
                + (nonce * _NONCE_STEP_M if i == last else 0.0),
                yaw_deg=math.nan,
                loiter_time_s=math.nan,
                gimbal_pitch_deg=math.nan,
                gimbal_yaw_deg=math.nan,
                camera_action=MissionItem.CameraAction.NONE,
                vehicle_action=MissionItem.VehicleAction.NONE,
            )
            for i, it in enumerate(items)
        ]
    )


def _from_mavsdk_item(item: Any) -> MissionItemSpec:
    return MissionItemSpec(
        latitude_deg=float(item.latitude_deg),
        longitude_deg=float(item.longitude_deg),
        relative_altitude_m=float(item.relative_altitude_m),
        speed_m_s=float(item.speed_m_s),
        acceptance_radius_m=float(item.acceptance_radius_m),
        is_fly_through=bool(item.is_fly_through),
    )


class Vehicle:
    """One autopilot over MAVSDK, as the agent sees it. Use as ``async with Vehicle(...)``."""

    def __init__(
        self,
        uav_id: str,
        *,
        link_timeout_s: float = 2.5,
        command_timeout_s: float = 3.0,
        on_shutdown: OnShutdown = "continue",
        position_rate_hz: float = 10.0,
        idle_position_rate_hz: float = 2.0,
    ) -> None:
        """Create the adapter; nothing is opened until :meth:`connect`.

        Args:
            uav_id: for logs.
            link_timeout_s: heartbeat age above which the link counts as lost [s].
            command_timeout_s: default deadline of a command (arm, start, hold, RTL) [s].
            on_shutdown: what :meth:`close` asks the vehicle to do if it is flying.
            position_rate_hz: GLOBAL_POSITION_INT rate asked of the vehicle (PX4 sends 50 Hz;
                every sample costs a Python callback for position and one for velocity).
            idle_position_rate_hz: the same while idle (:meth:`set_idle`): a hovering UAV's
                position is all a planning round needs of it.
        """
        _install_log_bridge()
        self.uav_id = uav_id
        self.link_timeout_s = link_timeout_s
        self.command_timeout_s = command_timeout_s
        self.on_shutdown: OnShutdown = on_shutdown
        self.position_rate_hz = position_rate_hz
        self.idle_position_rate_hz = idle_position_rate_hz
        self._idle = False
        self._rates_due = asyncio.Event()
        self._rates_due.set()
        self._mavsdk: Any = None
        self._system: Any = None
        self._sysid = 0
        self._telemetry: Any = None
        self._mission: Any = None
        self._action: Any = None
        self._param: Any = None
        self._direct: Any = None
        self._tasks: set[asyncio.Task[None]] = set()
        self._native_calls: set[asyncio.Future[Any]] = set()
        self._state = VehicleState()
        self._changed = asyncio.Event()
        self._uploads = 0
        self._reset_expect: tuple[int, int, int, asyncio.Event] | None = None
        """(new item count, current and total before the upload, set once the switch is seen)."""
        self._held = False
        """A hold was commanded and no mission started since: the vehicle is (or is about to
        be) in HOLD whatever the 1 Hz heartbeat's mode still says."""
        self._closed = False

    # ------------------------------------------------------------------ lifecycle

    async def __aenter__(self) -> Vehicle:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def connect(self, url: str, *, timeout_s: float) -> None:
        """Open ``url`` (e.g. ``udpin://127.0.0.1:14540``) and wait for the first autopilot.

        Raises:
            ConnectTimeout: no autopilot heartbeat within ``timeout_s``.
            ConnectFailed: the connection could not be opened (malformed URL).
        """
        if self._mavsdk is not None:
            raise VehicleError(f"{self.uav_id}: already connected")
        t0 = time.monotonic()
        self._mavsdk = Mavsdk(
            Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        )
        try:
            # MAVSDK's own wait ends first (it returns None); the outer deadline only guards
            # against a hang. Cancelling the wait just as MAVSDK's timer fires, and destroying
            # the instance while its callback runs, crashed the native core (seen in CI).
            async with asyncio.timeout(timeout_s + 2.0):
                await self._mavsdk.add_any_connection(url)
                remaining_s = max(0.1, timeout_s - (time.monotonic() - t0))
                system = await self._mavsdk.first_autopilot(timeout_s=remaining_s)
        except TimeoutError:
            system = None
        except MavsdkConnectionError as e:
            self._destroy()
            raise ConnectFailed(f"{self.uav_id}: cannot open {url}: {e}") from e
        if system is None:
            await asyncio.sleep(_SETTLE_S)  # let a late native callback finish first
            self._destroy()
            raise ConnectTimeout(f"{self.uav_id}: connect {url}", timeout_s)
        self._system = system
        self._sysid = int(await system.get_system_id())
        self._telemetry = TelemetryAsync(system)
        self._mission = MissionAsync(system)
        self._action = ActionAsync(system)
        self._param = ParamAsync(system)
        self._direct = MavlinkDirectAsync(system)
        now = time.monotonic()
        connected = bool(await system.is_connected())
        self._publish(connected=connected, link_ok=connected, last_heartbeat_s=now)
        self._start_streams()
        self._spawn(self._apply_rates())
        log.info(
            "%s: connected to autopilot %d on %s in %.2f s", self.uav_id, self._sysid, url, now - t0
        )

    async def close(self, *, timeout_s: float = 2.0) -> None:
        """Do the ``on_shutdown`` action if flying, stop every stream, release MAVSDK.

        Never raises for the vehicle's sake: a failed shutdown action is logged.
        """
        if self._closed:
            return
        self._closed = True
        try:
            await self._shutdown_action(timeout_s)
        finally:
            tasks = list(self._tasks)
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self._tasks.clear()
            if self._native_calls:
                await asyncio.wait(set(self._native_calls), timeout=_NATIVE_DRAIN_S)
            self._destroy()
            log.info("%s: vehicle adapter closed (on_shutdown=%s)", self.uav_id, self.on_shutdown)

    async def _shutdown_action(self, timeout_s: float) -> None:
        if self._mavsdk is None or not self._state.in_air or self.on_shutdown == "continue":
            return
        try:
            if not self._state.link_ok:
                raise LinkLost("link down at shutdown; the vehicle keeps flying its mission")
            if self.on_shutdown == "hold":
                await self.hold(timeout_s=timeout_s)
            else:
                await self.return_to_launch(timeout_s=timeout_s)
        except VehicleError as e:
            log.warning("%s: shutdown action %s failed: %s", self.uav_id, self.on_shutdown, e)

    def _destroy(self) -> None:
        for name in ("_direct", "_param", "_action", "_mission", "_telemetry"):
            plugin = getattr(self, name)
            if plugin is not None:
                plugin.destroy()
                setattr(self, name, None)
        self._system = None
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None

    # ------------------------------------------------------------------ state fan-out

    @property
    def state(self) -> VehicleState:
        """The latest snapshot."""
        return self._state

    def _publish(self, **changes: Any) -> None:
        old = self._state
        if all(getattr(old, k) == v for k, v in changes.items()):
            return
        self._state = dataclasses.replace(old, version=old.version + 1, **changes)
        self._changed.set()
        self._changed = asyncio.Event()

    async def updates(self) -> AsyncIterator[VehicleState]:
        """Yield the current snapshot, then every newer one (coalesced if the reader is slow)."""
        seen = -1
        while True:
            state = self._state
            if state.version != seen:
                seen = state.version
                yield state
            else:
                await self._changed.wait()

    async def wait_for(
        self, predicate: Callable[[VehicleState], bool], *, timeout_s: float, what: str
    ) -> VehicleState:
        """The first snapshot satisfying ``predicate``; VehicleTimeout named ``what`` if none."""
        try:
            async with asyncio.timeout(timeout_s):
                async for state in self.updates():
                    if predicate(state):
                        return state
        except TimeoutError as e:
            raise VehicleTimeout(f"{self.uav_id}: {what}", timeout_s) from e
        raise AssertionError("updates() never ends")  # pragma: no cover

    async def wait_healthy(self, *, timeout_s: float) -> VehicleState:
        """Wait until the vehicle can fly a mission (position, home, armable or armed).

        Raises:
            HealthTimeout: not ready within ``timeout_s``.
        """
        try:
            return await self.wait_for(lambda s: s.ready, timeout_s=timeout_s, what="healthy")
        except VehicleTimeout as e:
            s = self._state
            raise HealthTimeout(
                f"{self.uav_id}: healthy (global_position_ok={s.global_position_ok}, "
                f"home_position_ok={s.home_position_ok}, armable={s.armable})",
                timeout_s,
            ) from e

    async def wait_link(self, *, timeout_s: float) -> VehicleState:
        """Wait until the link is up (again)."""
        return await self.wait_for(lambda s: s.link_ok, timeout_s=timeout_s, what="link back")

    # ------------------------------------------------------------------ telemetry streams

    def _start_streams(self) -> None:
        t, m = self._telemetry, self._mission
        streams: dict[str, Callable[[], AsyncIterator[Any]]] = {
            "position": t.subscribe_position,
            "velocity": t.subscribe_velocity_ned,
            "home": t.subscribe_home,
            "mission_progress": m.subscribe_mission_progress,
            "flight_mode": t.subscribe_flight_mode,
            "battery": t.subscribe_battery,
            "armed": t.subscribe_armed,
            "in_air": t.subscribe_in_air,
            "health": t.subscribe_health,
            "connection": self._system.is_connected_state,
            "heartbeat": lambda: self._direct.subscribe_message("HEARTBEAT"),
        }
        for name, subscribe in streams.items():
            handler = getattr(self, f"_on_{name}")
            self._spawn(self._supervised(name, subscribe, handler))
        self._spawn(self._watchdog())

    def _spawn(self, coro: Awaitable[None]) -> None:
        task: asyncio.Task[None] = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _supervised(
        self,
        name: str,
        subscribe: Callable[[], AsyncIterator[Any]],
        handler: Callable[[Any], None],
    ) -> None:
        """Run one subscription for the adapter's lifetime; restart it after a failure."""
        while True:
            try:
                async for sample in subscribe():
                    handler(sample)
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("%s: telemetry stream %s failed; restarting", self.uav_id, name)
            await asyncio.sleep(_RESTART_BACKOFF_S)

    def set_idle(self, idle: bool) -> None:
        """Ask for the idle (``True``) or the flying position rate; applied in the background."""
        if idle != self._idle:
            self._idle = idle
            self._rates_due.set()

    async def _apply_rates(self) -> None:
        """Keep the vehicle's stream rates at what the agent needs (module docs).

        Runs for the adapter's lifetime: at connect, at every :meth:`set_idle` change, and when
        the link returns. A refused or unanswered rate is not fatal: the vehicle keeps its own.
        """
        unused_done = False
        while True:
            await self._rates_due.wait()
            self._rates_due.clear()
            if not self._state.link_ok:
                unused_done = False  # asked again once the watchdog sees the link back
                continue
            if not unused_done:
                unused_done = True
                for stream in _UNUSED_STREAMS:
                    await self._try_rate(stream, _UNUSED_STREAM_RATE_HZ, logging.DEBUG)
            rate_hz = self.idle_position_rate_hz if self._idle else self.position_rate_hz
            if not await self._try_rate("position", rate_hz, logging.WARNING):
                await asyncio.sleep(_RESTART_BACKOFF_S)
                self._rates_due.set()

    async def _try_rate(self, stream: str, rate_hz: float, level: int) -> bool:
        """Ask ``stream`` for ``rate_hz``; False only when asking again may help (no answer)."""
        setter = getattr(self._telemetry, f"set_rate_{stream}")
        try:
            await self._command(
                f"set {stream} rate", lambda: setter(rate_hz), self.command_timeout_s
            )
        except VehicleError as e:
            log.log(level, "%s: could not set the %s rate to %g Hz: %s",
                    self.uav_id, stream, rate_hz, e)
            return isinstance(e, CommandDenied)  # denied: asking again will not help
        return True

    async def _watchdog(self) -> None:
        """Liveness as a small loop: link_ok = connected and heartbeat younger than the timeout."""
        while True:
            s = self._state
            ok = s.connected and s.heartbeat_age_s() <= self.link_timeout_s
            if ok != s.link_ok:
                if ok:
                    log.warning("%s: vehicle link is back", self.uav_id)
                    self._rates_due.set()
                else:
                    log.warning(
                        "%s: vehicle link lost (connected=%s, heartbeat age %.1f s)",
                        self.uav_id,
                        s.connected,
                        s.heartbeat_age_s(),
                    )
                self._publish(link_ok=ok)
            await asyncio.sleep(_WATCHDOG_PERIOD_S)

    def _on_position(self, p: Any) -> None:
        self._publish(**position_changes(p))

    def _on_velocity(self, v: Any) -> None:
        self._publish(**velocity_changes(v))

    def _on_home(self, h: Any) -> None:
        self._publish(**home_changes(h))

    def _on_mission_progress(self, p: Any) -> None:
        current, total = int(p.current), int(p.total)
        expect = self._reset_expect
        if expect is not None and total == expect[0]:
            # The new mission is active when its count shows up, or the index went back. The
            # vehicle may already be past item 0 (close waypoints at speed) by the first
            # report: that is still the new mission, flown from its start.
            _, old_current, old_total, seen = expect
            if current == 0 or total != old_total or current < old_current:
                seen.set()
        self._publish(mission_current=current, mission_total=total)

    def _on_flight_mode(self, mode: Any) -> None:
        self._publish(flight_mode=str(getattr(mode, "name", mode)))

    def _on_battery(self, b: Any) -> None:
        self._publish(**battery_changes(b))

    def _on_armed(self, armed: Any) -> None:
        self._publish(armed=bool(armed))

    def _on_in_air(self, in_air: Any) -> None:
        self._publish(in_air=bool(in_air))

    def _on_health(self, h: Any) -> None:
        self._publish(**health_changes(h))

    def _on_connection(self, connected: Any) -> None:
        self._publish(connected=bool(connected))

    def _on_heartbeat(self, msg: Any) -> None:
        if int(msg.system_id) == self._sysid and int(msg.component_id) == 1:
            self._publish(last_heartbeat_s=time.monotonic())

    # ------------------------------------------------------------------ remote calls

    def _require(self, what: str) -> None:
        if self._mission is None:
            raise VehicleError(f"{self.uav_id}: {what} before connect (or after close)")
        if not self._state.link_ok:
            raise LinkLost(f"{self.uav_id}: {what}: vehicle link is down")

    def _mission_failure(
        self, what: str, e: Any, timeout_s: float, refused: Callable[[str], VehicleError]
    ) -> VehicleError:
        """The agent error for a MissionError that retrying at once will not fix."""
        if e.result in _LINK_RESULTS_MISSION:
            return LinkLost(f"{self.uav_id}: {what}: {e.result.name}")
        if e.result == MissionResult.TIMEOUT:
            if not self._state.link_ok:
                return LinkLost(f"{self.uav_id}: {what}: timed out, link down")
            return VehicleTimeout(f"{self.uav_id}: {what}", timeout_s)
        return refused(str(e.result.name))

    async def _command(self, what: str, call: Callable[[], Awaitable[T]], timeout_s: float) -> T:
        """One remote command under a deadline, its failure translated into agent.errors."""
        self._require(what)
        try:
            async with asyncio.timeout(timeout_s):
                return await self._native(call())
        except TimeoutError as e:
            raise VehicleTimeout(f"{self.uav_id}: {what}", timeout_s) from e
        except (ActionError, TelemetryError, ParamError) as e:
            link_results, timeout_result = _RESULTS[type(e)]
            if e.result in link_results:
                raise LinkLost(f"{self.uav_id}: {what}: {e.result.name}") from e
            if e.result == timeout_result:
                raise VehicleTimeout(f"{self.uav_id}: {what}", timeout_s) from e
            raise CommandDenied(what, e.result.name) from e
        except MissionError as e:
            denied = self._mission_failure(what, e, timeout_s, lambda r: CommandDenied(what, r))
            raise denied from e

    def _native(self, call: Awaitable[T]) -> Awaitable[T]:
        """``call`` shielded from our deadlines, and remembered until it returns.

        MAVSDK's asyncio plugins run each blocking native call on a worker thread: a deadline
        that cancels the await leaves that thread inside libcmavsdk. Releasing MAVSDK under it
        took its timeout handler away, so the call never returned and the interpreter hung
        joining the thread at exit (seen in CI). ``close`` waits for these first.
        """
        task = asyncio.ensure_future(call)
        self._native_calls.add(task)
        task.add_done_callback(_forget_native)
        task.add_done_callback(self._native_calls.discard)
        return asyncio.shield(task)

    async def _transfer(
        self,
        what: str,
        call: Callable[[], Awaitable[T]],
        cancel: Callable[[], Awaitable[Any]],
        timeout_s: float,
        refused: Callable[[str], VehicleError],
    ) -> tuple[T, int]:
        """A mission transfer under a deadline, retried with back-off on BUSY or a lost packet.

        MAVSDK answers BUSY while another transfer runs, and also just after one ended; it
        answers TIMEOUT when the vehicle stopped answering mid-transfer (retried while the link
        is up: a lossy link, or a vehicle that timed out a stalled transfer).
        Returns the call's result and the number of attempts.
        """
        self._require(what)
        attempts = 0
        backoff_s = _BUSY_FIRST_BACKOFF_S
        try:
            async with asyncio.timeout(timeout_s):
                while True:
                    attempts += 1
                    try:
                        return await self._native(call()), attempts
                    except MissionError as e:
                        lossy = e.result == MissionResult.TIMEOUT and self._state.link_ok
                        if e.result != MissionResult.BUSY and not lossy:
                            raise self._mission_failure(what, e, timeout_s, refused) from e
                        if lossy:
                            # Let the vehicle drop its stalled side of the transfer first.
                            log.warning(
                                "%s: %s timed out with the link up; retry in %.1f s",
                                self.uav_id,
                                what,
                                _STALLED_BACKOFF_S,
                            )
                            await asyncio.sleep(_STALLED_BACKOFF_S)
                            continue
                    log.debug("%s: %s BUSY, retry in %.2f s", self.uav_id, what, backoff_s)
                    await asyncio.sleep(backoff_s)
                    backoff_s = min(2.0 * backoff_s, _BUSY_MAX_BACKOFF_S)
        except TimeoutError as e:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(cancel(), 0.5)
            raise VehicleTimeout(f"{self.uav_id}: {what}", timeout_s) from e

    async def upload(self, mission: ApprovedMission, *, timeout_s: float = 5.0) -> UploadReport:
        """Upload an approved mission, retrying with back-off while MAVSDK answers BUSY.

        Raises:
            UploadRefused: the vehicle refused it (any result but BUSY, TIMEOUT, NO_SYSTEM).
            LinkLost: the link is down.
            VehicleTimeout: not accepted within ``timeout_s`` (the transfer is cancelled).
        """
        if not isinstance(mission, ApprovedMission):
            raise TypeError(
                "Vehicle.upload takes an ApprovedMission from agent.autopilot.safety_gate")
        self._uploads += 1
        plan = _to_mavsdk_plan(mission.items, self._uploads % _NONCE_CYCLE)
        t0 = time.monotonic()
        _, attempts = await self._transfer(
            "upload",
            lambda: self._mission.upload_mission(plan),
            lambda: self._mission.cancel_mission_upload(),
            timeout_s,
            lambda result: UploadRefused(result, self.uav_id),
        )
        accepted = time.monotonic()
        log.info(
            "%s: mission of %d items accepted in %.3f s (%d attempts)",
            self.uav_id,
            len(mission.items),
            accepted - t0,
            attempts,
        )
        return UploadReport(
            items=len(mission.items),
            attempts=attempts,
            duration_s=accepted - t0,
            accepted_monotonic_s=accepted,
        )

    async def download(self, *, timeout_s: float = 5.0) -> tuple[MissionItemSpec, ...]:
        """The mission the vehicle holds, as specs (to compare with what was uploaded)."""
        plan, _ = await self._transfer(
            "download mission",
            lambda: self._mission.download_mission(),
            lambda: self._mission.cancel_mission_download(),
            timeout_s,
            lambda result: CommandDenied("download mission", result),
        )
        return tuple(_from_mavsdk_item(it) for it in plan.mission_items)

    async def arm_and_start(self, *, timeout_s: float | None = None) -> None:
        """Arm if on the ground, then start (or continue) the mission.

        PX4 takes off by itself to the first item's altitude when started on the ground.

        Raises:
            CommandDenied: arming or the mode change was refused (e.g. not armable).
        """
        deadline_s = self.command_timeout_s if timeout_s is None else timeout_s
        if not self._state.armed:
            await self._command("arm", lambda: self._action.arm(), deadline_s)
        await self._command("start mission", lambda: self._mission.start_mission(), deadline_s)
        self._held = False
        log.info("%s: armed and mission started", self.uav_id)

    async def replace_mission_in_flight(
        self,
        mission: ApprovedMission,
        *,
        timeout_s: float = 5.0,
        verify_s: float = 2.0,
        force_item0: bool = False,
    ) -> UploadReport:
        """Upload a new mission while flying and make the vehicle fly it from its item 0.

        - MISSION mode: PX4 switches to the new item 0 by itself; this waits up to ``verify_s``
          to see MAVSDK report the new mission (its item count, or the index going back); with
          ``force_item0`` it sets the current item to 0 if it does not
          (``report.current_item_forced``). Off by default: a mission of the same length whose
          switch went unseen was forced back to an item 0 already behind the vehicle, which
          turned round in front of its follower (seen in a swarm run); PX4 flies a new upload
          from item 0 by itself, and every upload is made distinct.
        - HOLD in the air (mission finished, paused, or a :meth:`hold` of ours): starts the new
          mission; after our own hold even while the heartbeat's mode still reads MISSION (a
          conflict hold's replan uploaded 6 ms after the hold was never started: the vehicle
          hovered 12.9 m short of its target for good). A mission that
          had just finished counts as HOLD while the mode still reads MISSION: PX4 hovers in
          HOLD at its end, and the mode comes with the 1 Hz heartbeat while the progress is
          fresher (an upload 0.4 s after the take-off mission ended was never flown: the
          vehicle hovered 3.6 s while its plan left without it, 20 UAVs).
        - On the ground: only uploads; nothing arms before :meth:`arm_and_start` (the go).
        - Any other mode (RTL, LAND: a failsafe or the operator): only uploads, never overrides.
        """
        n = len(mission.items)
        reset = asyncio.Event()
        before = self._state
        self._reset_expect = (n, before.mission_current, before.mission_total, reset)
        try:
            report = await self.upload(mission, timeout_s=timeout_s)
            s = self._state
            if not s.in_air or s.flight_mode not in ("MISSION", "HOLD"):
                if s.in_air:
                    log.warning(
                        "%s: new mission uploaded but not started: vehicle in %s",
                        self.uav_id,
                        s.flight_mode,
                    )
                return report
            if s.flight_mode == "HOLD" or before.mission_complete or self._held:
                await self._command(
                    "start mission", lambda: self._mission.start_mission(), self.command_timeout_s
                )
                self._held = False
                return report
            try:
                async with asyncio.timeout(verify_s):
                    await reset.wait()
                return report
            except TimeoutError:
                pass
        finally:
            self._reset_expect = None
        if not force_item0:
            log.info("%s: new mission uploaded; its switch was not seen within %.1f s",
                     self.uav_id, verify_s)
            return report
        log.warning(
            "%s: vehicle did not restart at item 0 within %.1f s (at %d/%d); setting it",
            self.uav_id,
            verify_s,
            self._state.mission_current,
            self._state.mission_total,
        )
        await self._command(
            "set current item 0",
            lambda: self._mission.set_current_mission_item(0),
            self.command_timeout_s,
        )
        return dataclasses.replace(report, current_item_forced=True)

    async def hold(self, *, timeout_s: float | None = None) -> None:
        """Stop and hover where it is (PX4 AUTO/LOITER); start resumes towards the same item."""
        deadline_s = self.command_timeout_s if timeout_s is None else timeout_s
        await self._command("hold", lambda: self._action.hold(), deadline_s)
        self._held = True

    async def set_speed(self, speed_m_s: float, *, timeout_s: float | None = None) -> None:
        """Fly the current mission (and what follows) at ``speed_m_s`` from now (DO_CHANGE_SPEED,
        ``Action.set_current_speed``; PX4 follows within about 0.3 s). The next item reached
        applies its own speed again."""
        deadline_s = self.command_timeout_s if timeout_s is None else timeout_s
        await self._command(f"set speed {speed_m_s:.2f} m/s",
                            lambda: self._action.set_current_speed(float(speed_m_s)), deadline_s)

    async def set_param(self, name: str, value: float, *, timeout_s: float | None = None) -> None:
        """Set a float parameter of the autopilot (e.g. MPC_XY_CRUISE)."""
        deadline_s = self.command_timeout_s if timeout_s is None else timeout_s
        await self._command(f"set {name} = {value:g}",
                            lambda: self._param.set_param_float(name, float(value)), deadline_s)

    async def return_to_launch(self, *, timeout_s: float | None = None) -> None:
        """Fly home and land (PX4 climbs to its RTL altitude first)."""
        deadline_s = self.command_timeout_s if timeout_s is None else timeout_s
        await self._command("return to launch", lambda: self._action.return_to_launch(), deadline_s)


def _forget_native(task: asyncio.Future[Any]) -> None:
    """Retrieve the outcome of a native call nobody awaits any more (no 'never retrieved')."""
    if not task.cancelled():
        task.exception()
