"""A network partition between hosts: each UAV in its own network namespace, cut off and healed.

Every UAV (its vehicle and its agent, as on one airframe) lives in its own network namespace
with an address on a private /24; the namespaces hang off a bridge in a hub namespace, like
radios on one network. Mid-flight, uav3's link to the hub goes down: the swarm splits into
{uav1, uav2} and {uav3}. Each side must keep flying safely on its own (>= d_s from every UAV on
the ground truth, the other side's included: they keep each other as ghosts), and once the link
comes back the swarm must merge again into one epoch with all members and equal digests.

The harness starts the processes itself (``sim`` runs everything on one loopback) with the same
command lines ``sim`` uses, under ``ip netns exec``, and judges the run with ``agent.sim.report``
exactly as ``sim`` does. Needs root and network namespaces; skipped with the reason otherwise.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from agent.sim.mission import MissionView, load_mission_view
from agent.sim.procs import Supervisor
from agent.sim.report import FaultRecord, UavFate, build_report, read_events, uav_finished
from agent.sim.track import merge_tracks, read_track_rows, tracks_enu
from tests.flights import RERUN_UNLESS_UNSAFE, check_safety

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "tests" / "data" / "faults-3uav.yaml"
"""The paper's 3-UAV scene at 0.6 scale: half the flight time."""
SPEEDUP = 5.0
SUBNET = "10.199.{}.{}"
ZENOH_PORT = 7447
MAVLINK_PORT = 14540
CUT_AT_S = 9.0
"""Wall seconds after every agent reported its go: uav3's link goes down."""
HEAL_AT_S = 16.0
"""... and comes back (7 s wall, 35 s of flight at x5: agents reopen Zenoh after 4 s silent)."""
DURATION_S = 70.0
SETTLE_WAIT_S = 5.0
"""At most this long (wall) for the vehicles to come to rest at their targets [s]."""
SETTLED_M = 0.3

pytestmark = [
    pytest.mark.slow,
    # A whole-swarm flight on a shared 2-core machine, like tests/test_sim_e2e.py: one rerun,
    # never for a safety failure.
    RERUN_UNLESS_UNSAFE,
]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


@dataclass(frozen=True)
class Net:
    """The namespaces of one run: a hub with a bridge and one namespace per UAV."""

    hub: str
    ns: dict[str, str]
    """UAV id -> its namespace."""
    addr: dict[str, str]
    hub_port: dict[str, str]
    """UAV id -> its veth end on the hub's bridge (down = the UAV's radio is cut off)."""

    def cut(self, uav: str, up: bool) -> None:
        _ip("-n", self.hub, "link", "set", self.hub_port[uav], "up" if up else "down")


@pytest.fixture
def net() -> Iterator[Net]:
    tag = f"{os.getpid() % 10000}"
    hub = f"swph{tag}"
    try:
        _ip("netns", "add", hub)
    except (OSError, subprocess.CalledProcessError) as exc:
        reason = getattr(exc, "stderr", "") or str(exc)
        pytest.skip(f"network namespaces unavailable here (`ip netns add` failed: {reason})")
    made = [hub]
    uavs = list(load_mission_view(MISSION).fleet)
    # a /24 per run, so that a leftover of a killed run cannot answer
    subnet = 1 + os.getpid() % 250
    try:
        _ip("-n", hub, "link", "set", "lo", "up")
        _ip("-n", hub, "link", "add", "br0", "type", "bridge")
        _ip("-n", hub, "link", "set", "br0", "up")
        ns, addr, port = {}, {}, {}
        for i, uav in enumerate(uavs, start=1):
            name = f"swp{i}x{tag}"
            _ip("netns", "add", name)
            made.append(name)
            ns[uav], addr[uav], port[uav] = name, SUBNET.format(subnet, i), f"vh{i}x{tag}"
            _ip("-n", hub, "link", "add", port[uav], "type", "veth", "peer", "name", "eth0",
                "netns", name)
            _ip("-n", hub, "link", "set", port[uav], "master", "br0", "up")
            _ip("-n", name, "link", "set", "lo", "up")
            _ip("-n", name, "addr", "add", f"{addr[uav]}/24", "dev", "eth0")
            _ip("-n", name, "link", "set", "eth0", "up")
        yield Net(hub, ns, addr, port)
    finally:
        for name in reversed(made):
            subprocess.run(["ip", "netns", "del", name], capture_output=True, timeout=10)


def _launch(sup: Supervisor, net: Net, mission: MissionView, work: Path,
            clock_epoch: float) -> None:
    """One vehicle and one agent per UAV in its namespace: sim's command lines."""
    py = sys.executable
    for i, (uav, start) in enumerate(mission.fleet.items(), start=1):
        lat, lon, alt = pymap3d.enu2geodetic(start[0], start[1], 0.0, *mission.origin)
        run_in = ["ip", "netns", "exec", net.ns[uav]]
        sup.start(f"vehicle {uav}", [
            *run_in, py, "-m", "sitl.vehicle", "--port", str(MAVLINK_PORT), "--sysid", str(i),
            "--home", f"{float(lat):.8f},{float(lon):.8f},{float(alt):.2f}",
            "--speedup", f"{SPEEDUP:g}", "--clock-epoch", f"{clock_epoch:.6f}",
            "--uav", uav, "--track", str(work / f"track-{uav}.csv"),
        ], f"vehicle-{uav}.log")  # fmt: skip
        argv = [
            *run_in, py, "-m", "agent", "run", "--mission", str(MISSION), "--id", uav,
            "--vehicle", f"udpin://127.0.0.1:{MAVLINK_PORT}",
            "--listen", f"tcp/{net.addr[uav]}:{ZENOH_PORT}",
            "--events", str(work / f"events-{uav}.jsonl"),
            "--clock-epoch", f"{clock_epoch:.6f}", "--speedup", f"{SPEEDUP:g}",
        ]  # fmt: skip
        for peer in mission.fleet:
            if peer != uav:
                argv += ["--connect", f"tcp/{net.addr[peer]}:{ZENOH_PORT}"]
        sup.start(f"agent {uav}", argv, f"agent-{uav}.log")


def _events(work: Path, uavs: Sequence[str]) -> dict[str, list[dict[str, Any]]]:
    return {u: read_events(work / f"events-{u}.jsonl") for u in uavs}


def _last_enu(work: Path, uav: str, mission: MissionView) -> tuple[float, float, float] | None:
    rows = read_track_rows(work / f"track-{uav}.csv", uav)
    if not rows:
        return None
    r = rows[-1]
    e, n, u = pymap3d.geodetic2enu(float(r.lat), float(r.lon), float(r.alt_m), *mission.origin)
    return (float(e), float(n), float(u))


def _settled(work: Path, uav: str) -> bool:
    """The vehicle moved less than SETTLED_M over its last simulated second of track."""
    rows = read_track_rows(work / f"track-{uav}.csv", uav)
    if len(rows) < 12:
        return False
    a, b = rows[-11], rows[-1]
    ea = pymap3d.geodetic2enu(float(a.lat), float(a.lon), float(a.alt_m), float(b.lat),
                              float(b.lon), float(b.alt_m))
    return math.hypot(float(ea[0]), float(ea[1])) < SETTLED_M


def _wait(what: str, deadline: float, done: Any, sup: Supervisor) -> None:
    while not done():
        dead = [p.name for p in sup.processes if not p.running() and not p.expected_exit]
        assert not dead, f"{dead} exited while waiting for {what}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.2)


def _epochs(events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [e for e in events if e.get("kind") == "epoch"]


def _digests_by_round(
    by: dict[str, list[dict[str, Any]]],
) -> dict[tuple[int, str], dict[str, str]]:
    """(epoch, announcer) -> observer -> digest; an agent logs each allocation right after
    the epoch it adopted."""
    out: dict[tuple[int, str], dict[str, str]] = {}
    for observer, evs in by.items():
        current: tuple[int, str] | None = None
        for e in evs:
            if e["kind"] == "epoch":
                current = (e["epoch"], e["announcer"])
            elif e["kind"] == "allocation" and current is not None and current[0] == e["epoch"]:
                out.setdefault(current, {})[observer] = e["digest"]
    return out


@pytest.mark.extended  # a whole flight in network namespaces; CI runs it
def test_partition_each_side_flies_safely_and_the_swarm_merges_again(
    net: Net, tmp_path: Path
) -> None:
    mission = load_mission_view(MISSION)
    uavs = list(mission.fleet)
    cut_off, rest = uavs[-1], uavs[:-1]
    clock_epoch = time.time()

    def sim_t() -> float:
        return SPEEDUP * (time.time() - clock_epoch)

    with Supervisor(tmp_path) as sup:
        _launch(sup, net, mission, tmp_path, clock_epoch)
        # no go needed: agents launch by themselves once the mission's whole fleet is live
        _wait("every agent's go", time.monotonic() + 60.0,
              lambda: all(any(e["kind"] == "go" for e in evs)
                          for evs in _events(tmp_path, uavs).values()), sup)
        go_wall = time.time()
        time.sleep(max(0.0, go_wall + CUT_AT_S - time.time()))
        net.cut(cut_off, up=False)
        cut_t_s = sim_t()
        time.sleep(max(0.0, go_wall + HEAL_AT_S - time.time()))
        net.cut(cut_off, up=True)
        heal_t_s = sim_t()

        def arrived() -> bool:
            evs = _events(tmp_path, uavs)
            merged = [e for evs_u in evs.values() for e in evs_u]
            return all(uav_finished(merged, u, _last_enu(tmp_path, u, mission), True, False)
                       for u in uavs)

        _wait("every UAV at its target", time.monotonic() + DURATION_S, arrived, sup)
        # and come to rest there: stopping a vehicle that still drifts past its target would
        # judge a sample on the way (the end-of-run race that sim itself has, issue 4)
        end = time.monotonic() + SETTLE_WAIT_S
        while time.monotonic() < end and not all(_settled(tmp_path, u) for u in uavs):
            time.sleep(0.2)
        wall_s = time.time() - go_wall
    events = [e for evs in _events(tmp_path, uavs).values() for e in evs]
    tracks = tracks_enu(merge_tracks(read_track_rows(tmp_path / f"track-{u}.csv", u)
                                     for u in uavs), mission.origin)
    report = build_report(
        mission=mission.name, safe_distance_m=mission.safe_distance_m, speedup=SPEEDUP,
        events=events, faults=[FaultRecord("partition", cut_off, cut_t_s, tuple(uavs))],
        tracks=tracks, threats=mission.threats,
        fates={u: UavFate("running", "running") for u in uavs}, ended="all_reached",
        wall_s=wall_s,
    )
    s = report["summary"]
    logs = f"logs in {tmp_path}"
    # Ground truth: nobody came closer than d_s to anybody, across the cut too; no threat.
    check_safety(report, logs)
    assert all(report["uavs"][u]["reached_target"] for u in uavs), (report["uavs"], logs)

    # The partition happened: the connected side lost uav3 (its Zenoh lease) and flew on in a
    # round without it; the cut-off side noticed its peers' silence (its Zenoh keeps their
    # tokens until the link is back, so the agent reopens its session, agent.runtime.agent._heal).
    # On the connected side Zenoh may stall all forwarding for ~10 s when it closes the dead
    # link at lease expiry (eclipse-zenoh/zenoh#2718): uav1 and uav2 can fall silent to each
    # other as well. Safety above holds either way.
    by = {u: [e for e in events if e.get("observer") == u] for u in uavs}
    during = [e for e in events if cut_t_s <= e["t_s"] <= heal_t_s]
    for u in rest:
        assert any(e["kind"] == "member_lost" and e["uav"] == cut_off and e["observer"] == u
                   for e in during), (u, logs)
        assert any(e["kind"] == "epoch" and cut_off not in e["members"] and e["observer"] == u
                   for e in during) or any(e["kind"] == "bus_reopened" and e["observer"] == u
                                           for e in during), (u, logs)
    assert any(e["observer"] == cut_off and (e["kind"] == "bus_reopened" or (
        e["kind"] == "member_lost" and e["uav"] in rest)) for e in during), logs

    # ... and merged again: every agent's last round is one and the same, with all members,
    # and every round's digests agree (a round is (epoch, announcer): both sides of a
    # partition may number theirs alike).
    finals = {u: _epochs(by[u])[-1] for u in uavs}
    assert len({(f["epoch"], f["announcer"]) for f in finals.values()}) == 1, (finals, logs)
    assert all(f["members"] == uavs and f["t_s"] >= heal_t_s for f in finals.values()), finals
    rounds = _digests_by_round(by)
    split = {r: d for r, d in rounds.items() if len(set(d.values())) > 1}
    assert not split, (split, logs)
    last = (finals[uavs[0]]["epoch"], finals[uavs[0]]["announcer"])
    assert sorted(rounds[last]) == uavs, rounds[last]
    reopened = sorted({e["observer"] for e in during if e["kind"] == "bus_reopened"})
    print(f"partition: cut t={cut_t_s:.1f} s, healed t={heal_t_s:.1f} s, merged in round "
          f"{last} at t={max(f['t_s'] for f in finals.values()):.1f} s; min separation "
          f"{s['min_separation_m']:.1f} m ({s['min_separation_uavs']}); Zenoh reopened by "
          f"{reopened}; {wall_s:.1f} s wall")

