"""``sim`` leaves no process behind: real child processes, real signals, /proc as the witness."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from agent.sim.procs import PortPool, Supervisor

ROOT = Path(__file__).resolve().parent.parent

# A child that starts a grandchild in its own group, writes both pids, and may ignore SIGTERM.
CHILD = """
import os, signal, subprocess, sys, time
if sys.argv[2] == "stubborn":
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
g = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
open(sys.argv[1], "w").write(f"{os.getpid()} {g.pid}")
time.sleep(600)
"""


def running(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie (a zombie no longer runs)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def wait_for(path: Path, timeout_s: float = 20.0) -> list[int]:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if path.exists() and len(path.read_text().split()) == 2:
            return [int(x) for x in path.read_text().split()]
        time.sleep(0.02)
    raise AssertionError(f"{path} never written")


def test_exception_inside_the_run_stops_children_and_grandchildren(tmp_path: Path) -> None:
    pids: list[int] = []
    with (
        pytest.raises(RuntimeError, match="boom"),
        Supervisor(tmp_path, stop_deadline_s=1.0) as sup,
    ):
        for k, mode in enumerate(("polite", "stubborn", "frozen")):
            pid_file = tmp_path / f"pids{k}"
            proc = sup.start(f"child {k}", [sys.executable, "-c", CHILD, str(pid_file), mode],
                             f"child{k}.log")  # fmt: skip
            pids += wait_for(pid_file)
            if mode == "frozen":
                sup.signal(proc, signal.SIGSTOP)
        assert all(running(p) for p in pids)
        raise RuntimeError("boom")
    assert len(pids) == 6
    assert [p for p in pids if running(p)] == []


def test_kill_reaps_at_once_and_marks_the_exit_expected(tmp_path: Path) -> None:
    with Supervisor(tmp_path) as sup:
        proc = sup.start("sleeper", [sys.executable, "-c", "import time; time.sleep(600)"], "s.log")
        sup.kill(proc)
        assert not proc.running() and proc.expected_exit
        assert proc.popen.returncode == -signal.SIGKILL


def test_ports_are_distinct() -> None:
    pool = PortPool()
    udp = [pool.udp() for _ in range(20)]
    tcp = [pool.tcp() for _ in range(20)]
    assert len(set(udp)) == 20 and len(set(tcp)) == 20


@pytest.mark.skipif(not (ROOT / "sitl" / "vehicle.py").exists(), reason="sitl.vehicle not merged")
def test_real_vehicles_are_stopped_when_the_run_fails(tmp_path: Path) -> None:
    pool = PortPool()
    procs = []
    with pytest.raises(KeyboardInterrupt), Supervisor(tmp_path) as sup:
        for n in (1, 2):
            argv = [sys.executable, "-m", "sitl.vehicle", "--port", str(pool.udp()),
                    "--sysid", str(n), "--home", "47.397742,8.545594,488.0",
                    "--speedup", "1", "--clock-epoch", f"{time.time():.3f}",
                    "--uav", f"uav{n}", "--track", str(tmp_path / f"track{n}.csv")]  # fmt: skip
            procs.append(sup.start(f"vehicle uav{n}", argv, f"vehicle{n}.log"))
        end = time.monotonic() + 30.0
        while not all((tmp_path / f"track{n}.csv").exists() for n in (1, 2)):
            assert all(p.running() for p in procs), [p.log_path.read_text() for p in procs]
            assert time.monotonic() < end, "vehicles wrote no track"
            time.sleep(0.05)
        raise KeyboardInterrupt
    assert [p.pid for p in procs if running(p.pid)] == []
    assert all(os.path.getsize(tmp_path / f"track{n}.csv") > 0 for n in (1, 2))


def test_children_do_not_inherit_the_signals_held_around_the_fork(tmp_path: Path) -> None:
    with Supervisor(tmp_path) as sup:
        proc = sup.start("sleeper", [sys.executable, "-c", "import time; time.sleep(600)"], "s.log")
        status = Path(f"/proc/{proc.pid}/status").read_text()
        blocked = int(
            next(ln for ln in status.splitlines() if ln.startswith("SigBlk:")).split()[1], 16
        )
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            assert not blocked & (1 << (sig - 1)), sig
        sup.signal(proc, signal.SIGTERM)  # and it acts on SIGTERM at once
        assert proc.popen.wait(timeout=10.0) == -signal.SIGTERM
