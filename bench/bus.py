"""Bus figures on loopback: pub/sub latency and peer-loss detection time (``python -m bench.bus``).

* Pub/sub round trip: a State is published, echoed by a second session, and received back; the
  baseline is the bare asyncio thread hop (``call_soon_threadsafe``) measured in the same run.
* Loss detection: a peer process holds a liveliness token; it is SIGKILLed (socket closes),
  closes its session (token withdrawn), or is SIGSTOPped (silent: only its lease reveals it).
  Time from the signal to the watcher's loss event, against the lease.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from agent.swarm import keys
from agent.swarm.bus import Bus, BusConfig, LivelinessChange
from agent.swarm.keys import Topic
from agent.swarm.messages import State, Status, encode

MISSION = "bench-bus"
REPO = Path(__file__).resolve().parents[1]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


async def _peer(listen: str, connect: str, lease_s: float) -> None:
    cfg = BusConfig(listen=(listen,), connect=(connect,), lease_s=lease_s)
    async with Bus.open(cfg) as bus:
        bus.declare_token(keys.alive(MISSION, "uav9", "bench0001"))
        print("ready", flush=True)
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        loop.add_signal_handler(signal.SIGTERM, stop.set)
        await stop.wait()


async def _round_trip(n: int) -> list[float]:
    a, b = _port(), _port()
    async with (
        Bus.open(BusConfig(listen=(_ep(a),), lease_s=1.0)) as bus_a,
        Bus.open(BusConfig(listen=(_ep(b),), connect=(_ep(a),), lease_s=1.0)) as bus_b,
    ):
        back = bus_a.subscribe(keys.uav_key(MISSION, Topic.STATE, "uav2"))
        fwd = bus_b.subscribe(keys.uav_key(MISSION, Topic.STATE, "uav1"))

        async def echo() -> None:
            async for _, payload in fwd:
                bus_b.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), payload)

        task = asyncio.create_task(echo())
        await asyncio.sleep(0.5)
        msg = encode(
            State("uav1", "x", (1, 2, 3), None, (0, 0, 0), 1.0, Status.FLYING, 1, "ab" * 32, True)
        )
        out: list[float] = []
        for _ in range(n):
            t0 = time.perf_counter()
            bus_a.publish(keys.uav_key(MISSION, Topic.STATE, "uav1"), msg)
            async with asyncio.timeout(2):
                await anext(back)
            out.append(time.perf_counter() - t0)
        task.cancel()
        return out


async def _thread_hop(n: int) -> list[float]:
    loop = asyncio.get_running_loop()
    out: list[float] = []
    for _ in range(n):
        fut: asyncio.Future[None] = loop.create_future()
        t0 = time.perf_counter()
        threading.Thread(target=loop.call_soon_threadsafe, args=(fut.set_result, None)).start()
        await fut
        out.append(time.perf_counter() - t0)
    return out


async def _loss(how: str, lease_s: float) -> float:
    watch, peer = _port(), _port()
    async with Bus.open(BusConfig(listen=(_ep(watch),), lease_s=lease_s)) as bus:
        sub = bus.liveliness(keys.alive_all(MISSION))
        proc = subprocess.Popen(
            [sys.executable, "-m", "bench.bus", "--peer", _ep(peer), _ep(watch), str(lease_s)],
            cwd=REPO,
            stdout=subprocess.PIPE,
            env={**os.environ, "PYTHONPATH": str(REPO)},
        )
        try:
            assert proc.stdout is not None
            line = await asyncio.wait_for(asyncio.to_thread(proc.stdout.readline), 15)
            assert line.strip() == b"ready", line
            change: LivelinessChange = await asyncio.wait_for(anext(sub), 5)
            assert change.alive
            await asyncio.sleep(0.3)
            t0 = time.perf_counter()
            sig = {"kill": signal.SIGKILL, "close": signal.SIGTERM, "freeze": signal.SIGSTOP}
            os.kill(proc.pid, sig[how])
            change = await asyncio.wait_for(anext(sub), 10 + lease_s)
            assert not change.alive
            return time.perf_counter() - t0
        finally:
            proc.kill()
            proc.wait()


def _row(name: str, xs: list[float], ref: float) -> str:
    med = statistics.median(xs)
    return f"{name:<34} {med * 1e3:9.2f} {max(xs) * 1e3:9.2f} {med / ref:8.2f}"


async def _main(runs: int) -> None:
    rt = await _round_trip(200)
    hop = await _thread_hop(200)
    print(f"{'pub/sub round trip (2 hops)':<34} {'median ms':>9} {'max ms':>9} {'ratio':>8}")
    print(_row("thread start + hop to the loop", hop, statistics.median(hop)))
    print(_row("State via Zenoh, echoed back", rt, statistics.median(hop)))
    print()
    print(f"{'loss detection':<34} {'median ms':>9} {'max ms':>9} {'/lease':>8}")
    for lease_s in (0.5, 1.0):
        for how in ("kill", "close", "freeze"):
            xs = [await _loss(how, lease_s) for _ in range(runs)]
            print(_row(f"{how} (lease {lease_s} s, n={runs})", xs, lease_s))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--peer", nargs=3, metavar=("LISTEN", "CONNECT", "LEASE_S"))
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    if args.peer:
        asyncio.run(_peer(args.peer[0], args.peer[1], float(args.peer[2])))
    else:
        asyncio.run(_main(args.runs))


if __name__ == "__main__":
    main()
