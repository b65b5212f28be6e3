"""sitl.relay between an autopilot and its agent (the ``sim --px4`` plumbing), proven with the
project's vehicle as the autopilot: real MAVSDK through the relay, the ground truth it writes,
the autopilot's clock it measures, and a link cut on its control port."""

from __future__ import annotations

import asyncio
import itertools
import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from agent.autopilot.vehicle import Vehicle
from tests.test_vehicle_adapter import HOME, REPO, _free_udp_port

SPEEDUP = 4


def _control(port: int, command: str) -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(2.0)
        s.sendto(command.encode(), ("127.0.0.1", port))
        return s.recv(256).decode()


@pytest.fixture
def relayed(tmp_path: Path) -> Iterator[tuple[int, int, Path, Path]]:
    """A vehicle sending to a relay port; the relay forwarding to an agent port."""
    px4_side, agent_port, control = _free_udp_port(), _free_udp_port(), _free_udp_port()
    track, stats = tmp_path / "track.csv", tmp_path / "relay.json"
    epoch = time.time()
    relay = subprocess.Popen(
        [sys.executable, "-m", "sitl.relay", "--listen", str(px4_side), "--agent-port",
         str(agent_port), "--uav", "uav1", "--track", str(track), "--clock-epoch", f"{epoch}",
         "--speedup", str(SPEEDUP), "--control-port", str(control), "--stats", str(stats)],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "sitl.vehicle", "--port", str(px4_side), "--sysid", "1",
         "--home", f"{HOME.lat},{HOME.lon},{HOME.alt}", "--speedup", str(SPEEDUP),
         "--clock-epoch", f"{epoch}"], cwd=REPO, stdout=subprocess.DEVNULL)
    try:
        yield agent_port, control, track, stats
    finally:
        for p in (vehicle, relay):
            p.terminate()
            p.wait(timeout=10)


async def test_mavsdk_flies_through_the_relay_which_writes_truth_and_cuts_the_link(
        relayed: tuple[int, int, Path, Path]) -> None:
    agent_port, control, track, stats = relayed
    async with Vehicle("uav1", link_timeout_s=1.0) as vehicle:
        await vehicle.connect(f"udpin://127.0.0.1:{agent_port}", timeout_s=10.0)
        state = await vehicle.wait_healthy(timeout_s=15.0)
        assert state.home is not None and abs(state.home.lat - HOME.lat) < 1e-6
        await asyncio.sleep(3.0)
        assert _control(control, "link down") == "ok"
        await vehicle.wait_for(lambda s: not s.link_ok, timeout_s=10.0, what="link lost")
        assert _control(control, "link up") == "ok"
        await vehicle.wait_link(timeout_s=10.0)
        assert _control(control, "warp 9").startswith("error")
    rows = track.read_text().splitlines()
    assert rows[0] == "t_s,uav,lat,lon,alt_m"
    t = [float(r.split(",")[0]) for r in rows[1:]]
    lat = [float(r.split(",")[2]) for r in rows[1:]]
    assert len(t) > 20 and all(b > a for a, b in itertools.pairwise(t))
    assert max(b - a for a, b in itertools.pairwise(t)) <= 1.0  # >= 5 rows a sim second
    assert abs(lat[-1] - HOME.lat) < 1e-5  # the vehicle's own reports: at home, on the ground
    for _ in range(20):  # rewritten every half second
        rate = json.loads(stats.read_text())["clock_rate"]
        if rate is not None:
            break
        await asyncio.sleep(0.5)
    assert rate == pytest.approx(SPEEDUP, rel=0.25)  # the vehicle's boot clock runs x4
