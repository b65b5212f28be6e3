"""Agreement latency of the epoch protocol over Zenoh (``python -m bench.coordination``).

Two survivors (uav2, uav3) run in this process; uav1, the announcer (the worst case: its loss
also moves the announcer role), runs in a subprocess and is SIGKILLed, or SIGSTOPped; a new
uav4 process joins. For each fault: from the signal (or the joiner's token appearing) to the
survivors seeing the membership change (detection), and from there to every survivor holding
the new epoch (agreement: debounce + announcement + delivery). Planning and upload are not
part of this; see the agent's benchmarks.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

from agent.protocol.epoch import Adopt
from agent.runtime.link import SwarmLink
from agent.runtime.listener import QueueListener
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.membership import MembershipEvent
from bench.bus import _ep, _port

MISSION = "bench-coord"
REPO = Path(__file__).resolve().parents[1]


async def _drive(link: SwarmLink, listener: QueueListener,
                 log: list[tuple[float, object]]) -> None:
    async for event in listener.events():
        log.append((time.perf_counter(), event))
        if isinstance(event, Adopt):
            link.publish_digest(event.announce.epoch, f"{event.announce.epoch:064x}", {})


async def _run(link: SwarmLink, listener: QueueListener, log: list[tuple[float, object]]) -> None:
    async with asyncio.TaskGroup() as tg:
        tg.create_task(link.run())
        tg.create_task(_drive(link, listener, log))


async def _agent(uav: str, listen: str, connect: str, lease_s: float) -> None:
    cfg = BusConfig(listen=(listen,), connect=(connect,), lease_s=lease_s)
    async with Bus.open(cfg) as bus:
        link, listener = SwarmLink.standalone(bus, MISSION, uav)
        print("ready", flush=True)
        await _run(link, listener, [])


def _spawn(uav: str, connect: str, lease_s: float) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "bench.coordination", "--agent", uav, _ep(_port()), connect,
         str(lease_s)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip


async def _until(pred: object, timeout_s: float = 15.0) -> None:
    assert callable(pred)
    async with asyncio.timeout(timeout_s):
        while not pred():
            await asyncio.sleep(0.005)


async def _one(fault: str, lease_s: float) -> tuple[float, float]:
    hub = _port()
    logs: list[list[tuple[float, object]]] = [[], []]
    async with (
        Bus.open(BusConfig(listen=(_ep(hub),), lease_s=lease_s)) as b2,
        Bus.open(BusConfig(listen=(_ep(_port()),), connect=(_ep(hub),), lease_s=lease_s)) as b3,
        asyncio.TaskGroup() as tg,
    ):
        pairs = [SwarmLink.standalone(b, MISSION, uav) for b, uav in ((b2, "uav2"), (b3, "uav3"))]
        coords = [link for link, _ in pairs]
        tasks = [tg.create_task(_run(link, listener, log))
                 for (link, listener), log in zip(pairs, logs, strict=True)]
        procs = [_spawn("uav1", _ep(hub), lease_s)]
        try:
            assert procs[0].stdout is not None
            await asyncio.wait_for(asyncio.to_thread(procs[0].stdout.readline), 15)
            want: tuple[str, ...] = ("uav1", "uav2", "uav3")
            await _until(lambda: all(c.machine.current and c.machine.current.members == want
                                     for c in coords))  # fmt: skip
            await asyncio.sleep(0.5)
            n = [len(log) for log in logs]
            t0 = time.perf_counter()
            if fault == "join":
                procs.append(_spawn("uav4", _ep(hub), lease_s))
                want = ("uav1", "uav2", "uav3", "uav4")
            else:
                os.kill(procs[0].pid, signal.SIGKILL if fault == "kill" else signal.SIGSTOP)
                want = ("uav2", "uav3")
            await _until(lambda: all(c.machine.current and c.machine.current.members == want
                                     for c in coords))  # fmt: skip
            await _until(lambda: all(any(isinstance(e, Adopt) for _, e in log[k:])
                                     for log, k in zip(logs, n, strict=True)))  # fmt: skip
            seen, adopted = [], []
            for log, k in zip(logs, n, strict=True):
                new = log[k:]
                seen.append(min(t for t, e in new if isinstance(e, MembershipEvent)))
                adopted.append(max(t for t, e in new if isinstance(e, Adopt)))
            if fault == "join":
                t0 = min(seen)  # process start-up is not the protocol's
            return max(seen) - t0, max(adopted) - max(seen)
        finally:
            for p in procs:
                p.kill()
                p.wait()
            for t in tasks:
                t.cancel()


async def _main(runs: int, lease_s: float) -> None:
    print(f"lease {lease_s} s, {runs} runs; medians [ms]")
    print(f"{'fault':<8} {'detection':>10} {'agreement':>10} {'total':>8}")
    for fault in ("kill", "freeze", "join"):
        rows = [await _one(fault, lease_s) for _ in range(runs)]
        det = statistics.median(r[0] for r in rows)
        agr = statistics.median(r[1] for r in rows)
        tot = statistics.median(r[0] + r[1] for r in rows)
        print(f"{fault:<8} {det * 1e3:10.1f} {agr * 1e3:10.1f} {tot * 1e3:8.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--agent", nargs=4, metavar=("UAV", "LISTEN", "CONNECT", "LEASE_S"))
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--lease", type=float, default=1.0)
    args = parser.parse_args()
    if args.agent:
        uav, listen, connect, lease = args.agent
        asyncio.run(_agent(uav, listen, connect, float(lease)))
    else:
        asyncio.run(_main(args.runs, args.lease))


if __name__ == "__main__":
    main()
