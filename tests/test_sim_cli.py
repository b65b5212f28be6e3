"""``swarmplan sim`` on the command line: bad input is exit 2; every way out stops everything."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agent.cli.main import main
from agent.errors import SimFailure
from agent.sim.mission import SimInputError, load_mission_view
from agent.sim.options import SimOptions
from agent.sim.orchestrator import run_sim

ROOT = Path(__file__).resolve().parent.parent

MISSION = """\
mission: sim-test
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
cruise: {altitude_m: 30.0, speed_m_s: 10.0}
safe_distance_m: 20.0
threats:
  - {name: radar, center: [300.0, 0.0], radius_m: 80.0, value: 1.0}
channels:
  - {name: top, gate: [[300.0, 80.0], [300.0, 200.0]], value: 1.0}
  - {name: bottom, gate: [[300.0, -80.0], [300.0, -200.0]], value: 1.0}
start_area: {center: [0.0, 0.0], radius_m: 50.0}
target_area: {center: [600.0, 0.0], radius_m: 50.0}
geofence:
  polygon: [[-100.0, -300.0], [700.0, -300.0], [700.0, 300.0], [-100.0, 300.0]]
  max_altitude_m: 120.0
allocation: {energy_coefficient: 4.0e-3, iterations: 200, seed: 0}
planner: {particles: 30, iterations: 100, waypoints: 4}
fleet:
  - {id: uav1, start: [0.0, 15.0]}
  - {id: uav2, start: [0.0, -15.0]}
"""


@pytest.fixture
def mission(tmp_path: Path) -> Path:
    p = tmp_path / "mission.yaml"
    p.write_text(MISSION)
    return p


def test_mission_view_has_what_sim_needs(mission: Path) -> None:
    view = load_mission_view(mission)
    assert view.name == "sim-test" and dict(view.fleet) == {
        "uav1": (0.0, 15.0),
        "uav2": (0.0, -15.0),
    }
    assert view.safe_distance_m == 20.0 and view.threats[0].radius_m == 80.0
    assert view.start_radius_m == 50.0


def test_invalid_mission_lists_the_field(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(MISSION.replace("safe_distance_m: 20.0", "safe_distance_m: -3"))
    with pytest.raises(SimInputError, match="safe_distance_m"):
        load_mission_view(p)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--kill-agent", "uav9@x"], "--kill-agent 'uav9@x'"),
        (["--kill-uav", "uav9@3"], "no UAV 'uav9'"),
        (["--thaw", "uav1@3"], "not frozen"),
        (["--join", "uav2@3"], "already exists"),
        (["--speedup", "0"], "--speedup"),
        (["--duration", "nan"], "--duration"),
        (["--report", "/nonexistent/dir/r.json"], "--report"),
    ],
)
def test_bad_input_is_exit_2_and_names_the_option(
    mission: Path, extra: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sim", str(mission), "--quiet", *extra]) == 2
    assert needle in capsys.readouterr().err


def test_invalid_or_missing_mission_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sim", str(tmp_path / "nope.yaml")]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text(MISSION.split("fleet:")[0])
    assert main(["sim", str(bad)]) == 2
    assert "fleet" in capsys.readouterr().err


def our_processes(marker: str) -> list[int]:
    """Processes (not zombies) whose command line mentions ``marker`` (the run's log folder)."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmd and state != "Z":
            found.append(int(d.name))
    return found


HAVE_VEHICLE = (ROOT / "sitl" / "vehicle.py").exists()
SLEEPER = f'exec {sys.executable} -c "import time; time.sleep(600)" "$@"'
"""Sleeps, with the real arguments on its command line (they name the run's log folder)."""


def fake_python(tmp_path: Path, agent: str) -> Path:
    """A python whose agents are ``agent`` (shell); vehicles are real (a sleeper if not merged)."""
    vehicle = ":" if HAVE_VEHICLE else SLEEPER
    p = tmp_path / "python"
    p.write_text(
        f'#!/bin/sh\nif [ "$2" = "agent" ]; then {agent}; fi\n'
        f'if [ "$2" = "sitl.vehicle" ]; then {vehicle}; fi\nexec {sys.executable} "$@"\n'
    )
    p.chmod(0o755)
    return p


def test_a_dying_agent_fails_the_start_with_its_log_and_stops_the_rest(
    mission: Path, tmp_path: Path
) -> None:
    logs, report = tmp_path / "logs", tmp_path / "report.json"
    opts = SimOptions(
        mission_path=mission, quiet=True, logs=logs, start_timeout_s=30.0, report=report,
        python=str(fake_python(tmp_path, "echo agent refuses >&2; exit 3")),
    )  # fmt: skip
    with pytest.raises(SimFailure) as exc:
        run_sim(opts, load_mission_view(mission))
    assert "agent refuses" in str(exc.value) and "exit 3" in str(exc.value)
    assert our_processes(str(logs)) == []
    rep = json.loads(report.read_text())
    assert rep["summary"]["ended"] == "start_failed" and not rep["summary"]["ok"]


SIM_SCRIPT = """
import os, sys
from pathlib import Path
from agent.sim.options import SimOptions
from agent.sim.orchestrator import run_sim
from agent.sim.mission import load_mission_view
e = os.environ
o = SimOptions(mission_path=Path(e["SIM_MISSION"]), quiet=True, logs=Path(e["SIM_LOGS"]),
               report=Path(e["SIM_REPORT"]), python=e["SIM_PYTHON"])
sys.exit(run_sim(o, load_mission_view(o.mission_path)).exit_code)
"""
"""A sim run whose paths come from the environment, so that its own command line does not
mention the log folder (the witness scans command lines for it)."""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_a_signal_to_sim_stops_every_child(
    mission: Path, tmp_path: Path, sig: signal.Signals
) -> None:
    logs, report = tmp_path / "logs", tmp_path / "report.json"
    env = {
        **os.environ,
        "SIM_MISSION": str(mission),
        "SIM_LOGS": str(logs),
        "SIM_REPORT": str(report),
        "SIM_PYTHON": str(fake_python(tmp_path, SLEEPER)),  # agents that never meet
    }
    sim = subprocess.Popen(
        [sys.executable, "-c", SIM_SCRIPT], cwd=ROOT, env=env, stderr=subprocess.PIPE
    )
    try:
        end = time.monotonic() + 30.0
        while len(our_processes(str(logs))) < 4:  # both vehicles and both agents are up
            assert sim.poll() is None, sim.stderr.read() if sim.stderr else ""
            assert time.monotonic() < end, "children never started"
            time.sleep(0.05)
        sim.send_signal(sig)
        code = sim.wait(timeout=30.0)
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    if sig == signal.SIGKILL:  # no clean-up possible: the kernel ends them (PR_SET_PDEATHSIG)
        assert code == -signal.SIGKILL
        end = time.monotonic() + 10.0
        while our_processes(str(logs)) and time.monotonic() < end:
            time.sleep(0.05)
        assert our_processes(str(logs)) == []
        return
    assert code == 1
    assert our_processes(str(logs)) == []
    rep = json.loads(report.read_text())
    assert rep["summary"]["ended"] == "interrupted" and not rep["summary"]["ok"]
