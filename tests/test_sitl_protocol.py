"""The vehicle's MAVLink side, checked with pymavlink as an independent raw client."""

from __future__ import annotations

import math
import struct
from collections.abc import AsyncIterator
from typing import Any

import pytest

from sitl.codec import Codec, mavlink
from sitl.geo import Origin
from sitl.testing import RawClient
from sitl.vehicle import Vehicle, VehicleConfig

M = mavlink
HOME = (47.397742, 8.545594, 488.0)
ORIGIN = Origin(*HOME)


@pytest.fixture
async def link() -> AsyncIterator[tuple[Vehicle, RawClient]]:
    client = RawClient()
    vehicle = Vehicle(VehicleConfig(target=("127.0.0.1", client.port), speedup=10.0,
                                    mission_timeout_s=0.6))
    await vehicle.start()
    await client.connect()
    try:
        yield vehicle, client
    finally:
        await vehicle.stop()
        client.close()


def waypoint(mav: Any, seq: int, east_m: float, north_m: float, up_m: float = 15.0,
             frame: int = 3, command: int = 16) -> Any:
    lat, lon, _ = ORIGIN.to_geodetic(east_m, north_m, 0.0)
    return mav.mission_item_int_encode(1, 1, seq, frame, command, int(seq == 0), 1, 0.0, 3.0,
                                       0.0, math.nan, round(lat * 1e7), round(lon * 1e7), up_m)


def is_type(name: str) -> Any:
    return lambda m: m.get_type() == name


async def upload(client: RawClient, items: list[Any], mission_type: int = 0) -> Any:
    """Answer the vehicle's requests with ``items``; returns the final MISSION_ACK."""
    client.drain()
    client.send(client.mav.mission_count_encode(1, 1, len(items), mission_type))
    while True:
        m = await client.wait(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"))
        if m.get_type() == "MISSION_ACK":
            return m
        assert (m.target_system, m.target_component) == (client.mav.srcSystem, 190)
        client.send(items[m.seq])


async def command(client: RawClient, cmd: int, *params: float, target: int = 1,
                  timeout_s: float = 2.0) -> list[Any]:
    """Send COMMAND_LONG; its COMMAND_ACKs (the first, and any within 0.1 s after it)."""
    p = list(params) + [math.nan] * (7 - len(params))
    client.drain()
    client.send(client.mav.command_long_encode(target, 1, cmd, 0, *p))
    try:
        first = await client.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd,
                                  timeout_s=timeout_s)
    except TimeoutError:
        return []
    got = await client.collect(0.1)
    return [first] + [m for m in got if m.get_type() == "COMMAND_ACK" and m.command == cmd]


async def test_mission_upload_download_and_crc_like_px4(link: tuple[Vehicle, RawClient]) -> None:
    vehicle, client = link
    mav = client.mav
    items = []
    for i, (e, n) in enumerate([(0, 30), (30, 30), (30, 0)]):
        items.append(waypoint(mav, 2 * i, e, n))
        items.append(mav.mission_item_int_encode(1, 1, 2 * i + 1, 2, 178, 0, 1, 1.0, 8.0, -1.0,
                                                 0.0, 0, 0, math.nan))
    ack = await upload(client, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    crc = Codec.opaque_id(ack)
    assert crc != 0 and crc == vehicle.mission.crc(0)
    current = await client.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.total == 6)
    assert Codec.opaque_id(current) == crc
    assert current.mission_state == 2 and current.mission_mode == 2  # NOT_STARTED, not MISSION

    client.send(mav.mission_request_list_encode(1, 1, 0))
    count = await client.wait_type("MISSION_COUNT")
    assert count.count == 6 and Codec.opaque_id(count) == crc
    for seq, sent in enumerate(items):
        client.send(mav.mission_request_int_encode(1, 1, seq, 0))
        got = await client.wait_type("MISSION_ITEM_INT")
        assert got.seq == seq and got.command == sent.command
        assert got.frame == (6 if sent.frame == 3 else sent.frame)  # PX4 returns frame 6
        assert (got.x, got.y, got.param2) == (sent.x, sent.y, sent.param2)
        assert got.current == int(seq == 0)
    client.send(mav.mission_ack_encode(1, 1, 0, 0))
    await client.collect(0.05)
    assert not vehicle.mission.busy

    client.send(mav.mission_clear_all_encode(1, 1, 0))
    cleared = await client.wait_type("MISSION_ACK")
    await client.collect(0.05)
    assert cleared.type == M.MAV_MISSION_ACCEPTED and vehicle.state.plan == ()
    for mission_type in (1, 2):  # fence and rally: empty, answered with count 0
        client.send(mav.mission_request_list_encode(1, 1, mission_type))
        empty = await client.wait_type("MISSION_COUNT")
        assert (empty.count, empty.mission_type) == (0, mission_type)
        client.send(mav.mission_ack_encode(1, 1, 0, mission_type))


async def test_busy_transfer_is_refused_and_times_out(link: tuple[Vehicle, RawClient]) -> None:
    vehicle, client = link
    other = RawClient(sysid=254, compid=190)
    other.vehicle_addr = client.vehicle_addr
    try:
        client.send(client.mav.mission_count_encode(1, 1, 3, 0))  # open, then stall
        first = await client.wait_type("MISSION_REQUEST_INT")
        assert first.seq == 0
        other.send(other.mav.mission_count_encode(1, 1, 2, 0))
        refused = await other.wait_type("MISSION_ACK")
        assert refused.type == M.MAV_MISSION_ERROR
        other.send(other.mav.mission_request_list_encode(1, 1, 0))  # download: ignored
        got = await other.collect(0.2)
        assert not [m for m in got if m.get_type() == "MISSION_COUNT"]
        retries = await client.collect(0.5)
        assert len([m for m in retries if m.get_type() == "MISSION_REQUEST_INT"]) >= 1
        await other.collect(0.5)  # > mission_timeout_s since the stalled sender's last word
        assert not vehicle.mission.busy
        ack = await upload(other, [waypoint(other.mav, 0, 0, 20), waypoint(other.mav, 1, 20, 0)])
        assert ack.type == M.MAV_MISSION_ACCEPTED

        client.send(client.mav.mission_request_list_encode(1, 1, 2))  # rally, never ACKed
        await client.wait_type("MISSION_COUNT")
        other.send(other.mav.mission_count_encode(1, 1, 2, 0))
        busy = await other.wait_type("MISSION_ACK")
        assert (busy.type, busy.mission_type) == (M.MAV_MISSION_ERROR, 2)  # pending type
    finally:
        other.close()


async def test_command_acks_like_px4(link: tuple[Vehicle, RawClient]) -> None:
    vehicle, client = link
    acks = await command(client, M.MAV_CMD_DO_SET_MODE, 1, 4, 3)
    assert [a.result for a in acks] == [0, 0]  # PX4 answers DO_SET_MODE twice
    assert (acks[0].target_system, acks[0].target_component) == (255, 190)
    assert [a.result for a in await command(client, M.MAV_CMD_MISSION_START, 0, 0)] == [
        M.MAV_RESULT_DENIED]
    assert [a.result for a in await command(client, 31999, 1)] == [M.MAV_RESULT_UNSUPPORTED]
    assert await command(client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=7,
                         timeout_s=0.3) == []  # another vehicle's command: no answer
    assert [a.result for a in await command(client, M.MAV_CMD_DO_SET_MODE, 1, 6, 0)] == [
        M.MAV_RESULT_TEMPORARILY_REJECTED]  # OFFBOARD without a setpoint stream

    client.drain()
    client.send(client.mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148,
                                               *[math.nan] * 6))
    version = await client.wait(lambda m: m.get_type() in ("AUTOPILOT_VERSION", "COMMAND_ACK"))
    assert version.get_type() == "AUTOPILOT_VERSION"  # the message first, then its ACK
    assert version.capabilities == 0xE8FF
    ack = await client.wait_type("COMMAND_ACK")
    assert ack.result == 0
    home = await command(client, M.MAV_CMD_REQUEST_MESSAGE, 242)
    assert [a.result for a in home] == [0]

    assert [a.result for a in await command(client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)] == [0]
    hb = await client.wait(lambda m: m.get_type() == "HEARTBEAT" and m.base_mode == 157)
    assert hb.custom_mode == 0x03040000 and hb.system_status == M.MAV_STATE_ACTIVE
    assert [a.result for a in await command(client, M.MAV_CMD_NAV_TAKEOFF,
                                            *[math.nan] * 6, 498.0)] == [0]
    hb = await client.wait(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 0x02040000)
    await client.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == 2,
                      timeout_s=5.0)
    # IN_AIR once within NAV_MC_ALT_RAD (0.8 m) of the take-off altitude, as on PX4
    assert vehicle.state.body.up_m == pytest.approx(10.0, abs=0.85)
    assert [a.result for a in await command(client, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)] == [
        M.MAV_RESULT_TEMPORARILY_REJECTED]  # not landed


async def test_message_rates_on_the_vehicle_clock() -> None:
    client = RawClient()
    async with Vehicle(VehicleConfig(target=("127.0.0.1", client.port), speedup=2.0)):
        await client.connect()
        got = await client.collect(1.6)
    client.close()
    pos = [m for m in got if m.get_type() == "GLOBAL_POSITION_INT"]
    span_s = (pos[-1].time_boot_ms - pos[0].time_boot_ms) / 1000.0
    assert span_s > 2.0

    def rate(name: str) -> float:
        return float(len([m for m in got if m.get_type() == name]) / span_s)

    assert 12.0 <= rate("GLOBAL_POSITION_INT") <= 22.0  # 20 Hz; a late tick under load drops one
    assert 3.5 <= rate("SYS_STATUS") <= 6.5
    assert 0.6 <= rate("HEARTBEAT") <= 1.5
    assert 0.6 <= rate("MISSION_CURRENT") <= 1.5
    sys_status = next(m for m in got if m.get_type() == "SYS_STATUS")
    assert sys_status.onboard_control_sensors_health == 0x1320C83F


async def test_set_message_interval_changes_a_stream(link: tuple[Vehicle, RawClient]) -> None:
    _, client = link
    acks = await command(client, M.MAV_CMD_SET_MESSAGE_INTERVAL, 245, 1e6)
    assert [a.result for a in acks] == [0]
    got = await client.collect(1.0)  # 10 simulated seconds at 10x
    n = len([m for m in got if m.get_type() == "EXTENDED_SYS_STATE"])
    assert 6 <= n <= 14  # 1 Hz now, down from 5 Hz
    assert [a.result for a in await command(client, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e6)
            ] == [M.MAV_RESULT_UNSUPPORTED]


def _frame(msg_id: int, payload: bytes, crc_extra: int, seq: int = 0) -> bytes:
    """A MAVLink 2 frame from raw parts, so tests can forge bad ones."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, 255, 190,
                         msg_id & 0xFFFF, msg_id >> 16)
    crc = mavlink.x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


async def test_bad_input_is_refused_then_a_valid_mission_flies(
    link: tuple[Vehicle, RawClient],
) -> None:
    vehicle, client = link
    mav = client.mav
    bad_before = vehicle.codec.bad_frames
    client.send_raw(b"\x00garbage\xfd\x09")
    good = client.codec.pack(mav.heartbeat_encode(6, 8, 0, 0, 0))
    client.send_raw(good[:-3])  # truncated
    client.send_raw(good[:-2] + b"\x00\x00")  # bad CRC
    client.send_raw(_frame(M.MAVLINK_MSG_ID_COMMAND_LONG, b"\x01", 152))  # short payload
    await client.collect(0.2)
    assert vehicle.codec.bad_frames > bad_before

    client.send(waypoint(mav, 0, 0, 10))  # an item with no transfer open: ignored
    assert not [m for m in await client.collect(0.2) if m.get_type().startswith("MISSION_ACK")]

    client.send(mav.mission_count_encode(1, 1, 2, 0))
    await client.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT" and m.seq == 0)
    client.send(waypoint(mav, 1, 0, 10))  # out of sequence: ignored, seq 0 asked again
    again = await client.wait_type("MISSION_REQUEST_INT")
    assert again.seq == 0
    client.send(waypoint(mav, 0, 0, 10, frame=10))  # terrain frame
    ack = await client.wait_type("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert (await upload(client, [waypoint(mav, 0, 0, 10, command=31)])).type == (
        M.MAV_MISSION_UNSUPPORTED)  # NAV_LOITER_TO_ALT is not flown here
    assert (await upload(client, [waypoint(mav, 0, 0, 10, up_m=math.nan)])).type == (
        M.MAV_MISSION_INVALID_PARAM7)
    client.send(mav.mission_count_encode(1, 1, 60000, 0))
    assert (await client.wait_type("MISSION_ACK")).type == M.MAV_MISSION_NO_SPACE
    client.send(mav.mission_request_list_encode(1, 1, 0))
    await client.wait_type("MISSION_COUNT")
    client.send(mav.mission_request_int_encode(1, 1, 5, 0))  # beyond the (empty) list
    assert (await client.wait_type("MISSION_ACK")).type == M.MAV_MISSION_INVALID_SEQUENCE
    nan_acks = await command(client, M.MAV_CMD_DO_SET_MODE, *[math.nan] * 7)
    assert [a.result for a in nan_acks] == [M.MAV_RESULT_UNSUPPORTED]
    assert vehicle.state.plan == ()

    items = [waypoint(mav, 0, 0, 15), waypoint(mav, 1, 15, 15)]
    assert (await upload(client, items)).type == M.MAV_MISSION_ACCEPTED
    assert [a.result for a in await command(client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)] == [0]
    assert len(await command(client, M.MAV_CMD_DO_SET_MODE, 1, 4, 4)) == 2
    done = await client.wait(
        lambda m: m.get_type() == "MISSION_CURRENT" and m.mission_state == 5, timeout_s=10.0)
    assert done.seq == 1
    reached = [m.seq for _, m in client.log if m.get_type() == "MISSION_ITEM_REACHED"]
    assert list(dict.fromkeys(reached)) == [0, 1]  # each item reported, in order
    hb = await client.wait_type("HEARTBEAT")
    assert hb.custom_mode == 0x03040000 and hb.base_mode == 157  # hovering, armed


async def test_fault_knobs(link: tuple[Vehicle, RawClient]) -> None:
    vehicle, client = link
    mav = client.mav
    items = [waypoint(mav, 0, 0, 15)]
    vehicle.reject_next_upload()
    assert (await upload(client, items)).type == M.MAV_MISSION_ERROR
    assert (await upload(client, items)).type == M.MAV_MISSION_ACCEPTED

    assert vehicle.control("timeout-upload") == "ok"
    client.send(mav.mission_count_encode(1, 1, 1, 0))
    got = await client.collect(0.4)
    assert not [m for m in got if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")]
    await client.collect(0.3)  # the upload's retries have stopped for a while
    assert (await upload(client, items)).type == M.MAV_MISSION_ACCEPTED

    assert vehicle.control("silence 0.4") == "ok"
    await client.collect(0.05)
    assert await client.collect(0.3) == []
    await client.connect()

    assert vehicle.control("gps lost") == "ok"
    client.drain()
    gps = await client.wait_type("GPS_RAW_INT")
    assert gps.fix_type == 0
    status = await client.wait_type("SYS_STATUS")
    assert not status.onboard_control_sensors_health & 0x10000020  # GPS, PREARM
    assert not [m for m in await client.collect(0.2) if m.get_type() == "GLOBAL_POSITION_INT"]
    acks = await command(client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert [a.result for a in acks] == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    vehicle.control("gps ok")
    assert vehicle.control("battery 12") == "ok"
    client.drain()
    battery = await client.wait_type("BATTERY_STATUS", timeout_s=3.0)
    assert battery.battery_remaining == 12
    assert battery.charge_state == M.MAV_BATTERY_CHARGE_STATE_LOW
    assert vehicle.control("fly to the moon").startswith("error: expected one of")
