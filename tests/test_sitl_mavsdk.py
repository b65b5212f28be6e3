"""The vehicle flown by the real MAVSDK 4.x (native asyncio API), as the agent flies PX4."""

from __future__ import annotations

import asyncio
import contextlib
import csv
import math
import signal
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import Any

import mavsdk
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.geofence import FenceType, GeofenceData, Point, Polygon
from mavsdk.plugins.mission import MissionError, MissionItem, MissionPlan, MissionResult
from mavsdk.plugins.telemetry import FlightMode

from sitl.geo import Origin
from sitl.modes import FlightMode as VehicleMode
from sitl.testing import free_udp_port
from sitl.vehicle import Vehicle, VehicleConfig

ORIGIN = Origin(47.397742, 8.545594, 488.0)
SPEEDUP = 20.0


def _quiet_mavsdk(level: Any, message: str, file: str | None, line: int) -> bool:
    return True  # keep the C++ core's log out of the test output


mavsdk.log_subscribe(_quiet_mavsdk)


def plan(points: list[tuple[float, float]], speed_m_s: float = 8.0,
         up_m: float = 20.0) -> MissionPlan:
    items = []
    for east, north in points:
        lat, lon, _ = ORIGIN.to_geodetic(east, north, 0.0)
        items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=up_m,
                                 speed_m_s=speed_m_s, is_fly_through=True,
                                 acceptance_radius_m=3.0))
    return MissionPlan(items)


async def until(pred: Callable[[], Awaitable[bool]], timeout_s: float = 20.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not await pred():
            await asyncio.sleep(0.02)


class Link:
    """One MAVSDK connection with the plugins the agent uses."""

    def __init__(self, system: Any) -> None:
        self.telemetry = TelemetryAsync(system)
        self.mission = MissionAsync(system)
        self.action = ActionAsync(system)
        self.geofence = GeofenceAsync(system)

    async def progress(self) -> tuple[int, int]:
        p = await self.mission.mission_progress()
        return int(p.current), int(p.total)

    async def healthy(self) -> bool:
        h = await self.telemetry.health()
        return bool(h.is_global_position_ok and h.is_home_position_ok and h.is_armable)


@contextlib.asynccontextmanager
async def connect(port: int) -> AsyncIterator[Link]:
    config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=10)
        assert system is not None
        link = Link(system)
        await until(link.healthy, 10.0)
        yield link


@pytest.fixture
async def flown() -> AsyncIterator[tuple[Vehicle, Link]]:
    port = free_udp_port()
    config = VehicleConfig(target=("127.0.0.1", port), speedup=SPEEDUP)
    async with Vehicle(config) as vehicle, connect(port) as link:
        yield vehicle, link


async def test_mavsdk_flies_a_mission_replans_in_flight_and_returns(
    flown: tuple[Vehicle, Link],
) -> None:
    vehicle, link = flown
    first = plan([(0.0, 40.0), (40.0, 40.0), (40.0, 0.0)])
    await link.mission.upload_mission(first)
    down = await link.mission.download_mission()
    assert len(down.mission_items) == 3
    for sent, got in zip(first.mission_items, down.mission_items, strict=True):
        assert got.latitude_deg == pytest.approx(sent.latitude_deg, abs=1e-7)
        assert got.longitude_deg == pytest.approx(sent.longitude_deg, abs=1e-7)
        assert got.relative_altitude_m == pytest.approx(20.0)
        assert got.speed_m_s == pytest.approx(8.0)
        assert got.is_fly_through and got.acceptance_radius_m == pytest.approx(3.0)

    await link.action.arm()
    await link.mission.start_mission()  # on the ground: takes off by itself
    await until(lambda: _is(link.telemetry.in_air(), True))
    await until(lambda: _progress_at_least(link, 1))
    assert await link.telemetry.flight_mode() == FlightMode.MISSION

    await link.mission.pause_mission()  # hold: pauses towards item 1
    await until(lambda: _is(link.telemetry.flight_mode(), FlightMode.HOLD))
    await asyncio.sleep(0.2)
    assert (await link.progress())[0] == 1
    await link.mission.start_mission()  # resumes towards the same item
    await until(lambda: _is(link.telemetry.flight_mode(), FlightMode.MISSION))
    assert (await link.progress())[0] == 1

    second = plan([(-40.0, 60.0), (-40.0, 10.0)], up_m=25.0)
    await link.mission.upload_mission(second)  # in flight, in MISSION mode: no new start
    await until(lambda: _is(link.progress(), (0, 2)))
    assert await link.telemetry.flight_mode() == FlightMode.MISSION
    await link.mission.set_current_mission_item(1)  # skip item 0: MISSION_SET_CURRENT
    assert await link.progress() == (1, 2)
    await until(lambda: _is(link.progress(), (2, 2)), 30.0)
    await until(lambda: _is(link.telemetry.flight_mode(), FlightMode.HOLD))
    assert await link.mission.is_mission_finished()
    assert await link.telemetry.armed() and await link.telemetry.in_air()
    b = vehicle.state.body
    assert math.hypot(b.east_m + 40.0, b.north_m - 10.0) < 4.0
    assert b.up_m == pytest.approx(25.0, abs=0.9)

    await link.mission.start_mission()  # a completed mission is not restarted
    await asyncio.sleep(0.3)
    assert vehicle.state.mode is VehicleMode.LOITER and vehicle.state.complete

    await link.action.return_to_launch()
    await until(lambda: _is(link.telemetry.flight_mode(), FlightMode.RETURN_TO_LAUNCH))
    await until(lambda: _is(link.telemetry.armed(), False), 30.0)
    assert not await link.telemetry.in_air()
    pos = await link.telemetry.position()
    assert pos.latitude_deg == pytest.approx(ORIGIN.lat_deg, abs=2e-6)
    assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.1)


async def test_mavsdk_takeoff_land_and_refusals(flown: tuple[Vehicle, Link]) -> None:
    vehicle, link = flown
    vehicle.reject_next_upload()
    with pytest.raises(MissionError) as err:
        await link.mission.upload_mission(plan([(0.0, 20.0)]))
    assert err.value.result in (MissionResult.ERROR, MissionResult.PROTOCOL_ERROR)
    await link.mission.upload_mission(plan([(0.0, 20.0)]))
    await link.mission.clear_mission()
    assert not vehicle.state.plan
    corners = [ORIGIN.to_geodetic(e, n, 0.0) for e, n in [(-50, -50), (50, -50), (50, 50)]]
    fence = Polygon([Point(lat, lon) for lat, lon, _ in corners], FenceType.INCLUSION)
    await link.geofence.upload_geofence(GeofenceData(polygons=[fence], circles=[]))
    assert len(vehicle.mission.stores[1]) == 3  # stored (not enforced)
    await link.geofence.clear_geofence()
    assert not vehicle.mission.stores[1]

    await link.action.set_takeoff_altitude(8.0)
    assert await link.action.get_takeoff_altitude() == pytest.approx(8.0)
    await link.action.arm()
    await link.action.takeoff()
    await until(lambda: _is(link.telemetry.flight_mode(), FlightMode.TAKEOFF))
    await until(lambda: _is(link.telemetry.flight_mode(), FlightMode.HOLD))
    # HOLD once within NAV_MC_ALT_RAD of the take-off altitude (PX4), then it settles there
    assert vehicle.state.body.up_m == pytest.approx(8.0, abs=0.85)
    await until(lambda: _near_up(vehicle, 8.0, 0.2))
    with pytest.raises(mavsdk.plugins.action.ActionError):
        await link.action.disarm()  # refused: in the air
    lat, lon, _ = ORIGIN.to_geodetic(15.0, -10.0, 0.0)
    await link.action.goto_location(lat, lon, ORIGIN.alt_m + 12.0, 0.0)  # DO_REPOSITION
    await until(lambda: _near(vehicle, (15.0, -10.0, 12.0)))
    assert await link.telemetry.flight_mode() == FlightMode.HOLD
    await link.action.land()
    await until(lambda: _is(link.telemetry.armed(), False), 20.0)
    assert vehicle.state.body.up_m == 0.0


async def _is(value: Awaitable[Any], expected: Any) -> bool:
    return bool(await value == expected)


async def _near_up(vehicle: Vehicle, up_m: float, tol_m: float) -> bool:
    return abs(vehicle.state.body.up_m - up_m) <= tol_m


async def _near(vehicle: Vehicle, target: tuple[float, float, float]) -> bool:
    b = vehicle.state.body
    return math.dist((b.east_m, b.north_m, b.up_m), target) < 0.5


async def _progress_at_least(link: Link, n: int) -> bool:
    return (await link.progress())[0] >= n


def _spawn(instance: int, port: int, epoch: float, track: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "sitl.vehicle", "--instance", str(instance), "--port", str(port),
         "--speedup", str(SPEEDUP), "--clock-epoch", repr(epoch), "--track", str(track),
         "--uav", f"uav{instance + 1}"],
        cwd=Path(__file__).resolve().parents[1], stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


async def _fly_one(port: int, east_m: float) -> int:
    async with connect(port) as link:
        await link.mission.upload_mission(plan([(east_m, 30.0), (east_m, 60.0)]))
        await link.action.arm()
        await link.mission.start_mission()
        await until(lambda: _is(link.progress(), (2, 2)), 30.0)
        return int(await link.telemetry.armed())


async def test_several_vehicles_on_their_own_ports_share_one_clock(tmp_path: Path) -> None:
    track = tmp_path / "track.csv"
    epoch = time.time()
    ports = [free_udp_port() for _ in range(3)]
    procs = [_spawn(i, port, epoch, track) for i, port in enumerate(ports)]
    try:
        armed = await asyncio.gather(*(_fly_one(p, 20.0 * i) for i, p in enumerate(ports)))
        assert armed == [1, 1, 1]
    finally:
        for p in procs:
            p.send_signal(signal.SIGTERM)
        codes = [p.wait(timeout=10) for p in procs]
    assert codes == [0, 0, 0], [p.stderr.read() for p in procs if p.stderr]

    with open(track, newline="") as f:
        rows = list(csv.DictReader(f))
    assert track.read_text().count("t_s,uav") == 1
    by_uav: dict[str, dict[float, tuple[float, float, float]]] = {}
    for r in rows:
        by_uav.setdefault(r["uav"], {})[float(r["t_s"])] = (
            float(r["lat"]), float(r["lon"]), float(r["alt_m"]))
    assert sorted(by_uav) == ["uav1", "uav2", "uav3"]
    common = set.intersection(*(set(t) for t in by_uav.values()))
    assert len(common) > 0.9 * min(len(t) for t in by_uav.values())  # one time grid
    for samples in by_uav.values():
        times = sorted(samples)
        assert len(times) / (times[-1] - times[0]) >= 5.0
        assert max(alt for _, _, alt in samples.values()) == pytest.approx(508.0, abs=0.5)
    for i, uav in enumerate(["uav1", "uav2", "uav3"]):  # each flew its own line
        lat, lon, _ = by_uav[uav][max(by_uav[uav])]
        east, north, _ = ORIGIN.to_enu(lat, lon, ORIGIN.alt_m)
        assert east == pytest.approx(20.0 * i, abs=3.5) and north == pytest.approx(60.0, abs=3.5)
