"""``swarmplan-vehicle``: the command line of one simulated vehicle (``sitl.vehicle.Vehicle``).

Bad arguments exit with code 2 and a message naming the option. Fault flags schedule the same
knobs the programmatic API has; ``--control-port`` takes them as text commands at run time.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import signal
import sys
from collections.abc import Sequence
from typing import Any, cast

from sitl.vehicle import Vehicle, VehicleConfig

__all__ = ["build_parser", "main"]


def _latlonalt(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--home: expected LAT,LON,ALT in degrees and metres, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"--home: {text!r} is out of range (lat, lon in deg)")
    return lat, lon, alt


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def _schedule(text: str) -> tuple[float, float]:
    try:
        at, dur = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected AT_S:DURATION_S, got {text!r}") from None
    return at, dur


def _factor(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--speed-factor: expected a positive number, got {text!r}") from None
    if not (0.1 <= v <= 3.0):
        raise argparse.ArgumentTypeError(f"--speed-factor: must be 0.1..3, got {text!r}")
    return v


def _wind(text: str) -> tuple[float, float]:
    try:
        speed, heading = (float(v) for v in text.split("@"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--wind: expected SPEED_M_S@FROM_DEG, got {text!r}") from None
    if not (0.0 <= speed <= 30.0 and math.isfinite(heading)):
        raise argparse.ArgumentTypeError(f"--wind: speed must be 0..30 m/s, got {text!r}")
    return speed, heading


def build_parser() -> argparse.ArgumentParser:
    """The ``swarmplan-vehicle`` argument parser."""
    p = argparse.ArgumentParser(
        prog="swarmplan-vehicle",
        description="A simulated PX4-like multicopter speaking MAVLink 2 over UDP.",
    )
    p.add_argument("--instance", type=int, default=0,
                   help="PX4 SITL instance i: sysid i+1, sends to 14540+i (default 0)")
    p.add_argument("--sysid", type=int, help="MAV_SYS_ID (default instance+1)")
    p.add_argument("--host", default="127.0.0.1", help="address telemetry goes to")
    p.add_argument("--port", type=int, help="UDP port telemetry goes to (default 14540+instance)")
    p.add_argument("--bind", default="127.0.0.1:0", help="local HOST:PORT (default any port)")
    p.add_argument("--home", type=_latlonalt, default=(47.397742, 8.545594, 488.0),
                   help="boot position LAT,LON,ALT_AMSL (default PX4's 47.397742,8.545594,488)")
    p.add_argument("--speedup", type=_positive, default=1.0,
                   help="simulated seconds per wall second")
    p.add_argument("--clock-epoch", type=float,
                   help="Unix time where the shared simulated clock is 0 (default now)")
    p.add_argument("--track", help="append t_s,uav,lat,lon,alt_m rows to this CSV file")
    p.add_argument("--uav", default="", help="uav column of the track (default uav<sysid>)")
    p.add_argument("--control-port", type=int,
                   metavar="PORT",
                   help="UDP port on 127.0.0.1 for text fault commands, one per datagram, "
                        "answered 'ok' or an error: silence SECONDS | reject-upload [CODE] | "
                        "timeout-upload | gps lost|ok | battery PCT | speed-factor F | "
                        "wind SPEED_M_S FROM_DEG | place EAST_M NORTH_M UP_M | status")
    p.add_argument("--battery", type=float, default=100.0, help="initial battery charge [%%]")
    p.add_argument("--silence", type=_schedule, action="append", default=[],
                   metavar="AT_S:DURATION_S", help="silence the link at wall time AT_S")
    p.add_argument("--gps-loss", type=float, action="append", default=[], metavar="AT_S",
                   help="lose GPS at wall time AT_S")
    p.add_argument("--low-battery", type=_schedule, action="append", default=[],
                   metavar="AT_S:PCT", help="drop the battery to PCT %% at wall time AT_S")
    p.add_argument("--reject-next-upload", action="store_true",
                   help="answer the first mission upload with MISSION_ACK ERROR")
    p.add_argument("--timeout-next-upload", action="store_true",
                   help="leave the first mission upload unanswered")
    p.add_argument("--speed-factor", type=_factor, default=1.0, metavar="F",
                   help="timing fault: fly F times the commanded speed (e.g. 0.85, 1.10)")
    p.add_argument("--wind", type=_wind, metavar="SPEED_M_S@FROM_DEG",
                   help="timing fault: a steady wind, e.g. 6@270 (6 m/s from the west)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return p


def _config(args: argparse.Namespace, parser: argparse.ArgumentParser) -> VehicleConfig:
    if args.instance < 0:
        parser.error("--instance: must be >= 0")
    sysid = args.sysid if args.sysid is not None else args.instance + 1
    if not 1 <= sysid <= 255:
        parser.error(f"--sysid: must be 1..255, got {sysid}")
    port = args.port if args.port is not None else 14540 + args.instance
    if not 1 <= port <= 65535:
        parser.error(f"--port: must be 1..65535, got {port}")
    host, _, bport = args.bind.rpartition(":")
    if not host or not bport.isdigit():
        parser.error(f"--bind: expected HOST:PORT, got {args.bind!r}")
    if not 0 <= args.battery <= 100:
        parser.error("--battery: must be 0..100")
    return VehicleConfig(
        sysid=sysid, target=(args.host, port), bind=(host, int(bport)), home=args.home,
        speedup=args.speedup, clock_epoch=args.clock_epoch, track_path=args.track,
        uav=args.uav, battery_pct=args.battery,
    )


class _Control(asyncio.DatagramProtocol):
    def __init__(self, vehicle: Vehicle) -> None:
        self._vehicle = vehicle
        self._transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        reply = self._vehicle.control(data.decode(errors="replace"))
        if self._transport is not None:
            self._transport.sendto(reply.encode() + b"\n", addr)


async def _amain(args: argparse.Namespace, config: VehicleConfig) -> int:
    loop = asyncio.get_running_loop()
    vehicle = Vehicle(config)
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    async with vehicle:
        control = None
        if args.control_port is not None:
            control, _ = await loop.create_datagram_endpoint(
                lambda: _Control(vehicle), local_addr=("127.0.0.1", args.control_port))
        if args.reject_next_upload:
            vehicle.reject_next_upload()
        if args.timeout_next_upload:
            vehicle.timeout_next_upload()
        if args.speed_factor != 1.0:
            vehicle.set_speed_factor(args.speed_factor)
        if args.wind is not None:
            vehicle.set_wind(*args.wind)
        for at, dur in args.silence:
            loop.call_later(at, vehicle.silence, dur)
        for at in args.gps_loss:
            loop.call_later(at, vehicle.set_gps, False)
        for at, pct in args.low_battery:
            loop.call_later(at, vehicle.set_battery, pct)
        await stop.wait()
        if control is not None:
            control.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the vehicle until SIGINT/SIGTERM; exit 2 on bad arguments."""
    parser = build_parser()
    args = parser.parse_args(argv)
    config = _config(args, parser)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    return asyncio.run(_amain(args, config))



if __name__ == "__main__":
    sys.exit(main())
