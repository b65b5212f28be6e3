"""The MAVSDK adapter against the project's sitl vehicle: real MAVSDK, real MAVLink over loopback.

Each test starts its own ``python -m sitl.vehicle`` on a free UDP port (sped up) and asserts on
what the vehicle reports and holds (its downloaded mission, its position), not on what the
adapter says about itself. ``SWARMPLAN_SITL_PATH`` (optional) is prepended to the simulator's
PYTHONPATH, to run against a sitl checkout that is not merged yet.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import signal
import socket
import subprocess
import sys
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from agent.autopilot.mission_items import GeoPoint, MissionItemSpec, mission_differences
from agent.autopilot.safety_gate import ApprovedMission, UploadLimits, check_mission
from agent.autopilot.state import VehicleState
from agent.autopilot.vehicle import OnShutdown, Vehicle
from agent.errors import (
    ConnectFailed,
    ConnectTimeout,
    LinkLost,
    UnsafeMission,
    UploadRefused,
    VehicleTimeout,
)
from planners.scene import Geofence, Scene, Threat, Trajectory

REPO = Path(__file__).resolve().parents[1]
HOME = GeoPoint(lat=47.397742, lon=8.545594, alt=488.0)
SPEEDUP = 8
SCENE = Scene(
    threats=(Threat(name="radar", center=(300.0, 0.0), radius_m=60.0),),
    channels=(),
    geofence=Geofence(
        polygon=((-500.0, -500.0), (800.0, -500.0), (800.0, 500.0), (-500.0, 500.0)),
        max_altitude_m=120.0,
    ),
    safe_distance_m=20.0,
    cruise_altitude_m=20.0,
    speed_m_s=8.0,
)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass(frozen=True)
class Sitl:
    """A running simulated vehicle: the port it sends to, and its process."""

    port: int
    proc: subprocess.Popen[bytes]


@pytest.fixture
def sitl(request: pytest.FixtureRequest) -> Iterator[Sitl]:
    """One simulated vehicle sending to a free port; killed afterwards whatever happens.

    Fault flags come from indirect parametrisation (``--reject-next-upload``...).
    """
    port = _free_udp_port()
    env = dict(os.environ)
    sitl_path = os.environ.get("SWARMPLAN_SITL_PATH")
    paths = [p for p in (sitl_path, str(REPO)) if p]
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    home = f"{HOME.lat},{HOME.lon},{HOME.alt}"
    cmd = [sys.executable, "-m", "sitl.vehicle", "--port", str(port), "--sysid", "1"]
    cmd += ["--home", home, "--speedup", str(SPEEDUP), *getattr(request, "param", [])]
    # ``-m`` puts the working directory first on sys.path: run from the sitl checkout.
    cwd = sitl_path or str(REPO)
    proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL)
    try:
        yield Sitl(port, proc)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
        proc.wait(timeout=5)


@pytest.fixture
async def vehicle(sitl: Sitl) -> AsyncIterator[Vehicle]:
    """The adapter connected to the ``sitl`` vehicle and healthy."""
    async with Vehicle("uav1", link_timeout_s=1.0) as connected:
        await connected.connect(f"udpin://127.0.0.1:{sitl.port}", timeout_s=5.0)
        await connected.wait_healthy(timeout_s=10.0)
        yield connected


def _mission(points: list[tuple[float, float, float]], speed_m_s: float = 8.0) -> ApprovedMission:
    traj = Trajectory(uav_id="uav1", waypoints=np.array(points), speed_m_s=speed_m_s)
    return check_mission(SCENE, traj, None, [], HOME, limits=UploadLimits(max_items=400)).approved()


def _distance_m(state: VehicleState, item: MissionItemSpec) -> float:
    """Rough 3-D distance between the vehicle and a mission item (equirectangular) [m]."""
    assert state.position is not None
    lat = math.radians(item.latitude_deg)
    dn = math.radians(state.position.lat - item.latitude_deg) * 6_371_000.0
    de = math.radians(state.position.lon - item.longitude_deg) * 6_371_000.0 * math.cos(lat)
    du = state.relative_altitude_m - item.relative_altitude_m
    return math.sqrt(dn * dn + de * de + du * du)


def _zigzag(n: int) -> list[tuple[float, float, float]]:
    """``n`` waypoints 0.5 m apart south of the threat (a long mission, not a sensible one)."""
    return [(0.5 * i, -100.0 + 5.0 * (i % 2), 20.0) for i in range(n)]


EAST = [(0.0, 0.0, 20.0), (60.0, 0.0, 20.0), (120.0, 0.0, 20.0), (180.0, 0.0, 20.0)]
NORTH = [(60.0, 40.0, 20.0), (60.0, 100.0, 20.0), (0.0, 100.0, 20.0)]


async def test_connect_without_a_vehicle_times_out_and_a_bad_url_fails() -> None:
    async with Vehicle("uav1") as vehicle:
        with pytest.raises(ConnectTimeout):
            await vehicle.connect(f"udpin://127.0.0.1:{_free_udp_port()}", timeout_s=0.5)
    async with Vehicle("uav1") as vehicle:
        with pytest.raises(ConnectFailed, match="CONNECTION_URL_INVALID"):
            await vehicle.connect("udpin://127.0.0.1:notaport", timeout_s=0.5)


async def test_healthy_then_upload_download_and_busy_retry(vehicle: Vehicle) -> None:
    state = vehicle.state
    assert state.link_ok and state.ready and not state.armed
    assert state.home is not None and abs(state.home.lat - HOME.lat) < 1e-6

    east = _mission(EAST)
    report = await vehicle.upload(east, timeout_s=3.0)
    assert report.items == len(EAST) and report.attempts >= 1
    held = await vehicle.download()
    assert mission_differences(east.items, held) == ()

    # The same mission again: each upload is made distinct (a millimetre nonce on the last
    # item's acceptance radius) so that the vehicle's mission CRC changes and it restarts at 0.
    await vehicle.upload(east, timeout_s=3.0)
    again = await vehicle.download()
    assert mission_differences(east.items, again) == ()
    assert again[-1].acceptance_radius_m != held[-1].acceptance_radius_m

    # A second upload while a long one (400 MAVLink items) is in flight: MAVSDK answers BUSY
    # at once, and the adapter retries it with back-off until the first is done.
    long_one = _mission(_zigzag(200))
    north = _mission(NORTH)
    first = asyncio.create_task(vehicle.upload(long_one, timeout_s=5.0))
    await asyncio.sleep(0.01)
    r_north = await vehicle.upload(north, timeout_s=5.0)
    r_long = await first
    assert r_long.attempts + r_north.attempts >= 3
    last = north if r_north.accepted_monotonic_s > r_long.accepted_monotonic_s else long_one
    assert mission_differences(last.items, await vehicle.download()) == ()

    # A plan through the threat never reaches the vehicle: its mission is unchanged.
    through = Trajectory(
        uav_id="uav1", waypoints=np.array([(0.0, 0.0, 20.0), (600.0, 0.0, 20.0)]), speed_m_s=8.0
    )
    verdict = check_mission(SCENE, through, None, [], HOME)
    with pytest.raises(UnsafeMission, match="threat"):
        await vehicle.upload(verdict.approved())
    with pytest.raises(TypeError, match="ApprovedMission"):
        await vehicle.upload(last.items)  # type: ignore[arg-type]
    assert mission_differences(last.items, await vehicle.download()) == ()


@pytest.mark.parametrize("sitl", [["--reject-next-upload"]], indirect=True)
async def test_refused_uploads_raise_and_keep_the_old_mission(vehicle: Vehicle) -> None:
    with pytest.raises(UploadRefused) as refused:
        await vehicle.upload(_mission(NORTH))
    assert refused.value.result == "PROTOCOL_ERROR"  # MISSION_ACK MAV_MISSION_ERROR
    assert await vehicle.download() == ()
    east = _mission(EAST)
    await vehicle.upload(east)
    # 300 waypoints = 600 MAVLink items (each with its speed item): more than PX4 stores.
    with pytest.raises(UploadRefused) as too_many:
        await vehicle.upload(_mission(_zigzag(300)))
    assert too_many.value.result == "TOO_MANY_MISSION_ITEMS"
    assert mission_differences(east.items, await vehicle.download()) == ()


@pytest.mark.parametrize("sitl", [["--timeout-next-upload"]], indirect=True)
async def test_an_unanswered_upload_is_retried_within_its_deadline(vehicle: Vehicle) -> None:
    north = _mission(NORTH)
    report = await vehicle.upload(north, timeout_s=10.0)
    assert report.attempts >= 2
    assert mission_differences(north.items, await vehicle.download()) == ()


async def test_takes_off_flies_and_continues_from_a_new_mission_item_0(vehicle: Vehicle) -> None:
    east = _mission(EAST)
    await vehicle.upload(east)
    await vehicle.arm_and_start()
    # PX4 takes off by itself to the first item's altitude, then flies the mission.
    await vehicle.wait_for(
        lambda s: s.in_air and s.relative_altitude_m > 15.0, timeout_s=10.0, what="took off"
    )
    flying = await vehicle.wait_for(
        lambda s: s.mission_current >= 2 and s.mission_total == len(EAST),
        timeout_s=15.0,
        what="past item 1",
    )
    assert flying.flight_mode == "MISSION" and _distance_m(flying, east.items[0]) > 30.0

    north = _mission(NORTH)
    report = await vehicle.replace_mission_in_flight(north, verify_s=3.0)
    assert not report.current_item_forced  # the vehicle restarted at item 0 by itself
    reached = await vehicle.wait_for(
        lambda s: _distance_m(s, north.items[0]) < 3.0, timeout_s=15.0, what="new item 0"
    )
    assert reached.mission_total == len(NORTH) and reached.mission_current <= 1
    assert mission_differences(north.items, await vehicle.download()) == ()

    # Had the vehicle not restarted by itself, the adapter can set item 0 (opt-in): with no time
    # to verify, it does, and the vehicle turns back to the new item 0 from past item 1.
    await vehicle.wait_for(lambda s: s.mission_current >= 2, timeout_s=15.0, what="past item 1")
    detour = _mission([(40.0, 80.0, 20.0), (0.0, 0.0, 20.0)])
    forced = await vehicle.replace_mission_in_flight(detour, verify_s=0.0, force_item0=True)
    assert forced.current_item_forced
    await vehicle.wait_for(
        lambda s: _distance_m(s, detour.items[0]) < 3.0, timeout_s=15.0, what="forced item 0"
    )


async def test_link_loss_is_reported_and_survived(sitl: Sitl, vehicle: Vehicle) -> None:
    await vehicle.upload(_mission(EAST))
    # The vehicle falls silent (sends nothing, answers nothing), as on a cut radio link.
    # SIGSTOP rather than a timed --silence: deterministic whatever the machine's load.
    os.kill(sitl.proc.pid, signal.SIGSTOP)
    try:
        lost = await vehicle.wait_for(lambda s: not s.link_ok, timeout_s=5.0, what="loss")
        assert lost.heartbeat_age_s() > vehicle.link_timeout_s
        with pytest.raises(LinkLost):
            await vehicle.upload(_mission(NORTH))
    finally:
        os.kill(sitl.proc.pid, signal.SIGCONT)
    back = await vehicle.wait_link(timeout_s=5.0)
    # The same subscriptions resume: fresh samples arrive after the link is back.
    since_s = back.last_heartbeat_s
    later = await vehicle.wait_for(
        lambda s: s.position_time_s > since_s + 0.5, timeout_s=5.0, what="telemetry resumed"
    )
    assert later.link_ok and later.ready
    north = _mission(NORTH)
    await vehicle.upload(north)
    assert mission_differences(north.items, await vehicle.download()) == ()


@pytest.mark.parametrize(
    ("on_shutdown", "mode_after"),
    [("continue", "MISSION"), ("hold", "HOLD"), ("rtl", "RETURN_TO_LAUNCH")],
)
async def test_what_the_vehicle_does_when_the_agent_shuts_down(
    sitl: Sitl, on_shutdown: OnShutdown, mode_after: str
) -> None:
    url = f"udpin://127.0.0.1:{sitl.port}"
    async with Vehicle("uav1", on_shutdown=on_shutdown) as agent_side:
        await agent_side.connect(url, timeout_s=5.0)
        await agent_side.wait_healthy(timeout_s=10.0)
        await agent_side.upload(_mission(EAST))
        await agent_side.arm_and_start()
        await agent_side.wait_for(
            lambda s: s.in_air and s.flight_mode == "MISSION" and s.relative_altitude_m > 10.0,
            timeout_s=10.0,
            what="flying",
        )
    # A fresh connection (as a restarted agent or a ground station) sees what the vehicle does.
    async with Vehicle("observer") as observer:
        await observer.connect(url, timeout_s=5.0)
        seen = await observer.wait_for(
            lambda s: s.in_air and s.flight_mode != "UNKNOWN", timeout_s=5.0, what="in the air"
        )
        assert seen.flight_mode == mode_after and seen.armed


async def _position_samples(vehicle: Vehicle, seconds: float) -> int:
    """How many fresh position samples arrive in ``seconds`` of wall time."""
    count, last_s = 0, vehicle.state.position_time_s

    async def counting() -> None:
        nonlocal count, last_s
        async for s in vehicle.updates():
            if s.position_time_s != last_s:
                count, last_s = count + 1, s.position_time_s

    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(seconds):
            await counting()
    return count


async def test_an_idle_vehicle_is_asked_for_fewer_position_samples(vehicle: Vehicle) -> None:
    # Ground truth is what the vehicle sends: at 8x, 10 Hz of sim time hits the simulator's
    # 40 Hz wall cap and 2 Hz gives 16 Hz; the two windows are measured back to back.
    await asyncio.sleep(0.5)  # the flying rate is asked at connect
    flying = await _position_samples(vehicle, 1.5)
    vehicle.set_idle(True)
    await asyncio.sleep(0.5)
    idle = await _position_samples(vehicle, 1.5)
    vehicle.set_idle(False)
    await asyncio.sleep(0.5)
    again = await _position_samples(vehicle, 1.5)
    assert idle < 0.7 * flying, (flying, idle)
    assert again > 1.4 * idle, (idle, again)


async def test_a_mission_uploaded_as_the_last_one_ends_is_flown(vehicle: Vehicle) -> None:
    """PX4 hovers in HOLD at a mission's end, but the mode comes with the 1 Hz heartbeat: an
    upload right after the progress says "finished" still reads MISSION, and PX4 would not
    fly it by itself. The adapter starts it (the vehicle in HOLD, the new mission flown)."""
    short = _mission([(0.0, 0.0, 20.0), (20.0, 0.0, 20.0)])
    await vehicle.upload(short)
    await vehicle.arm_and_start()
    await vehicle.wait_for(lambda s: s.mission_complete, timeout_s=30.0, what="finished")
    north = _mission(NORTH)
    await vehicle.replace_mission_in_flight(north, verify_s=1.0)
    flying = await vehicle.wait_for(
        lambda s: s.flight_mode == "MISSION" and s.mission_total == len(NORTH)
        and not s.mission_complete and _distance_m(s, north.items[0]) < 3.0,
        timeout_s=15.0, what="new item 0 reached")
    assert flying.in_air


async def test_a_mission_uploaded_right_after_our_hold_is_flown(vehicle: Vehicle) -> None:
    """A conflict hold's replan is uploaded milliseconds after the hold, while the 1 Hz
    heartbeat still reads MISSION: the new mission must still be started (a vehicle once
    hovered 12.9 m short of its target for good)."""
    east = _mission([(0.0, -150.0, 20.0), (300.0, -150.0, 20.0)])
    await vehicle.upload(east)
    await vehicle.arm_and_start()
    await vehicle.wait_for(lambda s: s.mission_current >= 1 and s.position is not None
                           and _distance_m(s, east.items[0]) > 25.0, timeout_s=40.0,
                           what="on its way east")
    await vehicle.hold(timeout_s=2.0)
    north = _mission(NORTH)
    await vehicle.replace_mission_in_flight(north, verify_s=0.5)
    flying = await vehicle.wait_for(
        lambda s: s.flight_mode == "MISSION" and _distance_m(s, north.items[0]) < 3.0,
        timeout_s=60.0, what="the new mission's item 0 reached")
    assert flying.in_air


async def test_a_speed_command_slows_the_mission_and_a_parameter_is_set(vehicle: Vehicle) -> None:
    await vehicle.set_param("MPC_XY_CRUISE", 8.0)
    long_leg = _mission([(0.0, -150.0, 20.0), (600.0, -150.0, 20.0)], speed_m_s=10.0)
    await vehicle.upload(long_leg)
    await vehicle.arm_and_start()

    def speed(s: VehicleState) -> float:
        assert s.velocity_ned_m_s is not None
        return math.hypot(s.velocity_ned_m_s[0], s.velocity_ned_m_s[1])

    await vehicle.wait_for(lambda s: s.mission_current >= 1 and s.velocity_ned_m_s is not None
                           and speed(s) > 6.0, timeout_s=20.0, what="cruising")
    await vehicle.set_speed(3.0)
    slowed = await vehicle.wait_for(lambda s: speed(s) < 3.6, timeout_s=10.0, what="slowed")
    assert slowed.flight_mode == "MISSION"  # still on its mission, only slower
    with pytest.raises(VehicleTimeout):  # PX4 (and the sitl) leave an unknown name unanswered
        await vehicle.set_param("NO_SUCH_PARAM", 1.0, timeout_s=3.0)


async def test_a_command_past_its_deadline_still_ends_before_mavsdk_is_released(sitl: Sitl) -> None:
    # MAVSDK answers an unknown parameter with TIMEOUT only after 3 s; our deadline is shorter.
    # Releasing MAVSDK under the pending native call left its worker thread blocked for good,
    # and the interpreter hung joining it at exit (CI ran out of time on it).
    async with Vehicle("uav1", link_timeout_s=1.0) as vehicle:
        await vehicle.connect(f"udpin://127.0.0.1:{sitl.port}", timeout_s=5.0)
        await vehicle.wait_healthy(timeout_s=10.0)
        with pytest.raises(VehicleTimeout):
            await vehicle.set_param("NO_SUCH_PARAM", 1.0, timeout_s=0.5)
    # Every worker thread has returned from libcmavsdk: the executor shuts down.
    await asyncio.wait_for(asyncio.get_running_loop().shutdown_default_executor(), 15.0)
