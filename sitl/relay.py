"""A MAVLink UDP relay between a real autopilot (PX4 SITL) and its agent, which writes the
ground truth from the autopilot's own position reports.

``swarmplan sim --px4 BUILD`` flies real PX4 SIH instances instead of the project's vehicle
simulator. PX4 instance i sends its API link to UDP 14540+i; this relay listens there, forwards
every datagram to the agent's MAVSDK port and the agent's datagrams back to PX4 (from the same
socket, so PX4 keeps answering it), and appends each GLOBAL_POSITION_INT to the ``--track`` file
(``t_s,uav,lat,lon,alt_m`` on the sim's shared clock, like the simulator's). It also measures
PX4's clock against wall time (``time_boot_ms``): on a loaded machine SIH runs slower than real
time, and a flight judged on wall time must say so.

A control port takes ``link down`` / ``link up`` (the relay drops both directions meanwhile:
a vehicle link loss) and ``quit``.

``python -m sitl.relay --listen 14540 --agent-port P --uav uav1 --track T.csv``
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import itertools
import json
import logging
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sitl.codec import mavlink
from sitl.track import TrackWriter

__all__ = ["ClockRate", "main"]

log = logging.getLogger("sitl.relay")

_FLUSH_S = 0.5
_ROW_PERIOD_S = 0.1


@dataclass
class ClockRate:
    """The autopilot's clock against wall time, from ``time_boot_ms`` of its messages."""

    first: tuple[float, float] | None = None
    """(wall [s], boot [s]) of the first sample."""
    last: tuple[float, float] | None = None
    samples: list[tuple[float, float]] = field(default_factory=list)
    """One per ``window_s`` of wall time, for the rate over the flight."""
    window_s: float = 5.0

    def add(self, wall_s: float, boot_s: float) -> None:
        if self.first is None:
            self.first = (wall_s, boot_s)
        if not self.samples or wall_s - self.samples[-1][0] >= self.window_s:
            self.samples.append((wall_s, boot_s))
        self.last = (wall_s, boot_s)

    @property
    def rate(self) -> float | None:
        """Autopilot seconds per wall second since the first sample (None before 2 s)."""
        if self.first is None or self.last is None or self.last[0] - self.first[0] < 2.0:
            return None
        return (self.last[1] - self.first[1]) / (self.last[0] - self.first[0])

    def slowest(self) -> float | None:
        """The lowest rate over any ``window_s`` window."""
        rates = [(b1 - b0) / (w1 - w0) for (w0, b0), (w1, b1)
                 in itertools.pairwise(self.samples) if w1 - w0 > 0.5]
        return min(rates) if rates else None


class _Side(asyncio.DatagramProtocol):
    def __init__(self, relay: Relay, name: str) -> None:
        self.relay, self.name = relay, name
        self.transport: Any = None

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.relay.received(self.name, data, addr)


class Relay:
    """Forwards between the autopilot side and the agent side; records the ground truth."""

    def __init__(self, listen_port: int, agent_port: int, uav: str, track: Path | None,
                 clock_epoch_s: float, stats: Path | None, speedup: float = 1.0) -> None:
        self.listen_port, self.agent_port, self.uav = listen_port, agent_port, uav
        self.clock_epoch_s = clock_epoch_s
        self.speedup = speedup
        self._last_row_s = -1e9
        self.track = TrackWriter(str(track), uav) if track is not None else None
        self.stats = stats
        self.px4_addr: tuple[str, int] | None = None
        self.link_up = True
        self.clock = ClockRate()
        self._parser: Any = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._px4_side: _Side | None = None
        self._agent_side: _Side | None = None
        self.forwarded = [0, 0]
        self.stop = asyncio.Event()

    def received(self, side: str, data: bytes, addr: tuple[str, int]) -> None:
        if side == "px4":
            self.px4_addr = addr
            self._observe(data)
            if self.link_up and self._agent_side is not None:
                self._agent_side.transport.sendto(data, ("127.0.0.1", self.agent_port))
                self.forwarded[0] += 1
        elif self.link_up and self.px4_addr is not None and self._px4_side is not None:
            self._px4_side.transport.sendto(data, self.px4_addr)
            self.forwarded[1] += 1

    def _observe(self, data: bytes) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # a frame the dialect does not know: not ours to judge
            return
        now = time.time()
        for msg in msgs:
            if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
                continue
            self.clock.add(now, msg.time_boot_ms / 1000.0)
            t_s = self.speedup * (now - self.clock_epoch_s)
            if self.track is not None and t_s - self._last_row_s >= _ROW_PERIOD_S:
                self._last_row_s = t_s  # PX4 sends 50 Hz; the track keeps 10 per sim second
                self.track.add(t_s, msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)

    def control(self, line: str) -> str:
        words = line.split()
        if words == ["link", "down"]:
            self.link_up = False
        elif words == ["link", "up"]:
            self.link_up = True
        elif words == ["quit"]:
            self.stop.set()
        else:
            return "error: unknown command (link down | link up | quit)"
        return "ok"

    def write_stats(self) -> None:
        if self.stats is None:
            return
        self.stats.write_text(json.dumps({
            "uav": self.uav, "clock_rate": self.clock.rate, "slowest_rate": self.clock.slowest(),
            "forwarded": {"to_agent": self.forwarded[0], "to_px4": self.forwarded[1]},
        }))

    async def run(self, control_port: int | None) -> None:
        loop = asyncio.get_running_loop()
        _, px4 = await loop.create_datagram_endpoint(lambda: _Side(self, "px4"),
                                                     local_addr=("127.0.0.1", self.listen_port))
        _, agent = await loop.create_datagram_endpoint(lambda: _Side(self, "agent"),
                                                       local_addr=("127.0.0.1", 0))
        self._px4_side, self._agent_side = px4, agent
        if control_port is not None:
            await loop.create_datagram_endpoint(lambda: _Control(self),
                                                local_addr=("127.0.0.1", control_port))
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self.stop.set)
        try:
            while not self.stop.is_set():
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self.stop.wait(), _FLUSH_S)
                if self.track is not None:
                    self.track.flush()
                self.write_stats()
        finally:
            if self.track is not None:
                self.track.close()
            self.write_stats()
            log.info("%s: PX4 clock at %s of wall time (slowest %s)", self.uav,
                     f"{self.clock.rate:.3f}" if self.clock.rate else "?",
                     f"{self.clock.slowest():.3f}" if self.clock.slowest() else "?")


class _Control(asyncio.DatagramProtocol):
    def __init__(self, relay: Relay) -> None:
        self.relay = relay
        self.transport: Any = None

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.transport.sendto(self.relay.control(data.decode(errors="replace")).encode(), addr)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl.relay", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--listen", type=int, required=True,
                        help="UDP port the autopilot's API link sends to (PX4: 14540 + i)")
    parser.add_argument("--agent-port", type=int, required=True,
                        help="UDP port of the agent's MAVSDK (udpin://127.0.0.1:PORT)")
    parser.add_argument("--uav", required=True, help="UAV id for the track rows")
    parser.add_argument("--track", type=Path, default=None, help="ground-truth CSV to append to")
    parser.add_argument("--clock-epoch", type=float, default=0.0,
                        help="wall time [s since the Unix epoch] that is t_s = 0")
    parser.add_argument("--speedup", type=float, default=1.0,
                        help="the sim clock's rate (PX4_SIM_SPEED_FACTOR)")
    parser.add_argument("--control-port", type=int, default=None,
                        help="UDP port for 'link down', 'link up', 'quit'")
    parser.add_argument("--stats", type=Path, default=None,
                        help="JSON file for the autopilot's clock rate, rewritten as it goes")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    relay = Relay(args.listen, args.agent_port, args.uav, args.track, args.clock_epoch,
                  args.stats, args.speedup)
    asyncio.run(relay.run(args.control_port))
    return 0


if __name__ == "__main__":
    sys.exit(main())
