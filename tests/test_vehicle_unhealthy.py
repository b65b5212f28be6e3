"""MAVSDK reports the vehicle unhealthy (no GPS fix) before the launch: nothing arms.

Real PX4 clears the PREARM_CHECK bit of SYS_STATUS while a pre-arm check fails (no global
position without GPS), MAVSDK's ``is_armable`` follows it, and an arm command is answered
TEMPORARILY_REJECTED ("Arming denied: Resolve system health failures first",
px4-reference/summary.md 2 and 4). The agent must not even try: it waits for health, and a go
given meanwhile launches nothing. Judged on the vehicle's own state and track; once the fix is
back, the same agent launches on a go (so it was the health gate that held it).
"""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pymap3d
import pytest

from agent.sim.mission import load_mission_view
from agent.sim.procs import PortPool, Supervisor
from agent.sim.report import read_events
from agent.sim.track import read_track_rows

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "mission_configs" / "paper-2uav.yaml"
SPEEDUP = 8.0
UNHEALTHY_WAIT_S = 4.0
"""Wall seconds the go has to (not) launch the vehicle without GPS."""

pytestmark = [pytest.mark.slow]


def control(port: int, command: str) -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(2.0)
        sock.sendto(command.encode(), ("127.0.0.1", port))
        return sock.recv(512).decode().strip()


def until(what: str, predicate: Callable[[], bool], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def test_no_gps_before_launch_nothing_arms_and_the_go_waits_for_health(tmp_path: Path) -> None:
    mission = load_mission_view(MISSION)
    uav, start = next(iter(mission.fleet.items()))
    ports = PortPool()
    mav, ctl, zenoh = ports.udp(), ports.udp(), ports.tcp()
    endpoint = f"tcp/127.0.0.1:{zenoh}"
    track, events = tmp_path / "track.csv", tmp_path / "events.jsonl"
    lat, lon, alt = pymap3d.enu2geodetic(start[0], start[1], 0.0, *mission.origin)
    epoch = time.time()
    py = sys.executable

    def go(sup: Supervisor) -> None:
        sup.start("go", [py, "-m", "agent", "go", str(MISSION), "--connect", endpoint],
                  "go.log").expected_exit = True

    def max_up_m() -> float:
        rows = read_track_rows(track, uav)
        return max((float(r.alt_m) - alt for r in rows), default=0.0)

    with Supervisor(tmp_path) as sup:
        sup.start("vehicle", [
            py, "-m", "sitl.vehicle", "--port", str(mav), "--sysid", "1",
            "--home", f"{float(lat):.8f},{float(lon):.8f},{float(alt):.2f}",
            "--speedup", f"{SPEEDUP:g}", "--clock-epoch", f"{epoch:.6f}", "--uav", uav,
            "--track", str(track), "--control-port", str(ctl), "--gps-loss", "0",
        ], "vehicle.log")  # fmt: skip
        until("the vehicle's control port", lambda: _answers(ctl), 10.0)
        agent = sup.start("agent", [
            py, "-m", "agent", "run", "--mission", str(MISSION), "--id", uav,
            "--vehicle", f"udpin://127.0.0.1:{mav}", "--listen", endpoint,
            "--events", str(events), "--clock-epoch", f"{epoch:.6f}", "--speedup", f"{SPEEDUP:g}",
        ], "agent.log")  # fmt: skip
        time.sleep(1.0)
        go(sup)
        time.sleep(UNHEALTHY_WAIT_S)
        status = control(ctl, "status")
        assert "armed=0" in status and "landed=ON_GROUND" in status, status
        assert max_up_m() < 0.5, "the vehicle left the ground without GPS"
        assert agent.running(), (tmp_path / "agent.log").read_text()[-2000:]
        assert not [e for e in read_events(events) if e["kind"] in ("go", "mission_accepted")]

        assert control(ctl, "gps ok") == "ok"
        until("the agent's token after health", lambda: any(
            e["kind"] == "member_joined" and e["uav"] == uav for e in read_events(events)), 20.0)
        go(sup)
        until("the take-off on the go", lambda: max_up_m() > 5.0, 30.0)
    assert any(e["kind"] == "go" for e in read_events(events))


def _answers(port: int) -> bool:
    try:
        return control(port, "status").startswith("mode=")
    except OSError:
        return False
