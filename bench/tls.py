"""The cost of mutual TLS with access control on the swarm bus (``python -m bench.tls``).

Plain TCP against the shipped TLS setup (``swarmplan certs`` certificates, the Zenoh config
``swarmplan certs --zenoh-acl`` writes: mTLS plus per-certificate access control), in the same
run, alternating, on loopback:

* discovery: from opening a session (connecting to a running peer) to seeing that peer's
  liveliness token: the TCP or TLS handshake, Zenoh's session set-up, the token's delivery;
* a planning round's communication: the announcer publishes an EpochAnnounce; every one of the
  N agents answers with its AllocationDigest and PlanCommit; the round is complete when every
  agent has decoded every other agent's digest and commit (what an agent waits for before it
  uploads; planning itself is not included: it is the same with or without TLS).

All agents run in this process (one clock); each has its own Zenoh session.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
import time
from collections.abc import AsyncIterator, Callable
from contextlib import AsyncExitStack, asynccontextmanager
from pathlib import Path

from agent.swarm import keys
from agent.swarm.acl import render_json5, tls_acl_config, write_tls_acl_config
from agent.swarm.bus import Bus, BusConfig, new_instance_id
from agent.swarm.certs import create_pki
from agent.swarm.decode import Decoder
from agent.swarm.keys import Topic
from agent.swarm.messages import AllocationDigest, EpochAnnounce, MemberSnapshot, PlanCommit, encode
from bench.bus import _port

MISSION = "bench-tls"
MODES = ("tcp", "mtls", "acl")
"""Plain TCP; mutual TLS alone; mutual TLS with access control (the shipped setup)."""


class _Net:
    """Bus configs of one mode: plain TCP, or mTLS + ACL with one certificate per UAV."""

    def __init__(self, mode: str, uavs: list[str], pki: Path | None) -> None:
        self.mode, self.uavs, self.pki = mode, uavs, pki

    def endpoint(self, port: int) -> str:
        return f"tcp/127.0.0.1:{port}" if self.mode == "tcp" else f"tls/localhost:{port}"

    def config(self, uav: str, listen: int, connect: int | None) -> BusConfig:
        target = self.endpoint(connect if connect is not None else listen)  # self: dropped
        file = None if self.pki is None else self.pki / f"zenoh-{self.mode}-{uav}.json5"
        return BusConfig(listen=(self.endpoint(listen),), connect=(target,), config_file=file,
                         multicast_scouting=False, lease_s=1.0)


def _make_pki(root: Path, uavs: list[str]) -> Path:
    create_pki(root, uavs, days=1)
    for uav in uavs:
        cred = str(root / uav)
        write_tls_acl_config(root / f"zenoh-acl-{uav}.json5", uavs, credentials_dir=cred)
        plain = tls_acl_config(uavs, credentials_dir=cred)
        del plain["access_control"]
        (root / f"zenoh-mtls-{uav}.json5").write_text(render_json5(plain, ["mTLS, no ACL"]))
    return root


async def _until(pred: Callable[[], bool], timeout_s: float = 15.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not pred():
            await asyncio.sleep(0.0005)


async def _discovery(net: _Net) -> float:
    """Open uav2's session towards a running uav1; until uav2 sees uav1's token [s]."""
    hub = _port()
    async with Bus.open(net.config("uav1", hub, None)) as a:
        a.declare_token(keys.alive(MISSION, "uav1", new_instance_id()))
        t0 = time.perf_counter()
        async with Bus.open(net.config("uav2", _port(), hub)) as b:
            sub = b.liveliness(keys.alive_all(MISSION))
            async with asyncio.timeout(15.0):
                async for change in sub:
                    if change.alive and "/uav1/" in change.key:
                        return time.perf_counter() - t0
    raise AssertionError("unreachable")


@asynccontextmanager
async def _mesh(net: _Net) -> AsyncIterator[list[Bus]]:
    """N sessions, each connected to the first (gossip completes the mesh), tokens all seen."""
    hub = _port()
    async with AsyncExitStack() as stack:
        buses: list[Bus] = []
        for i, uav in enumerate(net.uavs):
            cfg = net.config(uav, hub if i == 0 else _port(), None if i == 0 else hub)
            bus = await stack.enter_async_context(Bus.open(cfg))
            bus.declare_token(keys.alive(MISSION, uav, new_instance_id()))
            buses.append(bus)
        n = len(buses)
        await _until(lambda: all(len(b.peers()) == n - 1 for b in buses))
        yield buses


class _Member:
    """One agent's side of a round: answer an announcement, collect everyone's answers."""

    def __init__(self, bus: Bus, uav: str, rank: int, n: int) -> None:
        self.bus, self.uav, self.rank, self.n = bus, uav, rank, n
        self.decoder = Decoder(MISSION)
        self.epoch = 0
        self.heard: dict[int, set[tuple[str, str]]] = {}
        self.done_s: dict[int, float] = {}

    def answer(self, epoch: int) -> None:
        self.epoch = epoch
        self.bus.publish(keys.uav_key(MISSION, Topic.ALLOC, self.uav),
                         encode(AllocationDigest(epoch, self.uav, f"{epoch:064x}")))
        wps = ((0.0, 30.0 * self.rank, 30.0), (1000.0, 30.0 * self.rank, 30.0))
        self.bus.publish(keys.uav_key(MISSION, Topic.PLAN, self.uav),
                         encode(PlanCommit(epoch, self.uav, 0, self.rank, "c", wps, 10.0, 0.0)))

    async def run(self) -> None:
        async for key, payload in self.bus.subscribe(keys.mission_all(MISSION),
                                                     remote_only=True):
            msg = self.decoder.decode(key, payload)
            if isinstance(msg, EpochAnnounce):
                self.answer(msg.epoch)
            elif isinstance(msg, AllocationDigest | PlanCommit):
                got = self.heard.setdefault(msg.epoch, set())
                got.add((type(msg).__name__, msg.uav))
                if len(got) == 2 * (self.n - 1) and msg.epoch not in self.done_s:
                    self.done_s[msg.epoch] = time.perf_counter()


async def _rounds(net: _Net, runs: int) -> list[float]:
    """``runs`` rounds on one mesh; each one's latency [s]."""
    out: list[float] = []
    async with _mesh(net) as buses, asyncio.TaskGroup() as tg:
        n = len(buses)
        members = [_Member(b, u, i, n) for i, (b, u) in enumerate(zip(buses, net.uavs,
                                                                     strict=True))]
        tasks = [tg.create_task(m.run()) for m in members]
        await asyncio.sleep(0.3)  # subscriptions declared everywhere
        ids = tuple(net.uavs)
        for epoch in range(1, runs + 2):  # the first round warms up
            ann = EpochAnnounce(epoch, ids[0], ids,
                                tuple(MemberSnapshot(u, (0.0, 0.0, 30.0)) for u in ids), 1, 0.5)
            t0 = time.perf_counter()
            buses[0].publish(keys.uav_key(MISSION, Topic.EPOCH, ids[0]), encode(ann))
            members[0].answer(epoch)
            await _until(lambda e=epoch: all(e in m.done_s for m in members))  # type: ignore[misc]
            if epoch > 1:
                out.append(max(m.done_s[epoch] for m in members) - t0)
            await asyncio.sleep(0.02)
        for t in tasks:
            t.cancel()
    return out


def _row(name: str, xs: dict[str, list[float]]) -> str:
    med = {m: statistics.median(xs[m]) for m in MODES}
    cells = "".join(f" {med[m] * 1e3:9.2f}" for m in MODES)
    ratios = "".join(f" {med[m] / med['tcp']:8.2f}" for m in MODES[1:])
    worst = "/".join(f"{max(xs[m]) * 1e3:.0f}" for m in MODES)
    return f"{name:<44}{cells}{ratios} {worst:>14}"


async def _main(runs: int, agents: int) -> None:
    uavs = [f"uav{i}" for i in range(1, agents + 1)]
    with tempfile.TemporaryDirectory(prefix="bench-tls-") as tmp:
        pki = _make_pki(Path(tmp) / "pki", uavs)
        nets = {m: _Net(m, uavs, None if m == "tcp" else pki) for m in MODES}
        disc: dict[str, list[float]] = {m: [] for m in MODES}
        for _ in range(runs):  # alternate, so drift of the machine's load hits both alike
            for mode in MODES:
                disc[mode].append(await _discovery(nets[mode]))
        rounds: dict[str, list[float]] = {m: [] for m in MODES}
        for _ in range(2):
            for mode in MODES:
                rounds[mode] += await _rounds(nets[mode], runs)
    print(f"TLS cost on loopback: plain TCP, mutual TLS, mutual TLS + access control; {agents} "
          "agents in one process")
    print(f"{'medians [ms]; ratio to tcp':<44} {'tcp':>9} {'mtls':>9} {'mtls+acl':>9} "
          f"{'mtls/tcp':>8} {'acl/tcp':>8} {'max (3 modes)':>14}")
    print(_row(f"discovery: open -> peer token (n={runs})", disc))
    print(_row(f"round: announce -> all digests+commits (n={len(rounds['tcp'])})", rounds))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--agents", type=int, default=4)
    args = parser.parse_args()
    asyncio.run(_main(args.runs, args.agents))


if __name__ == "__main__":
    main()
