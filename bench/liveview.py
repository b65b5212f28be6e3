"""The live view under load: ``swarmplan watch`` beside a 20-UAV sim, with a browser on it.

One run of ``swarmplan sim mission_configs/swarm-20.yaml --watch PORT`` (speedup 1 by default:
the agents' State rates are wall rates, so the watch hears what it would from a real swarm of
20: about 100 States a second in flight). Headless Chromium (Debian's, via Playwright) shows
the page the whole time. Every ``--interval`` seconds this samples:

* the watch process's CPU time from ``/proc`` (:mod:`bench.procstat`): its CPU use, as a
  percentage of one core, per window (the browser's is the operator's machine's, not counted);
* the page's own frame counter (``window.watchStats``): updates per second that the page drew;
* ``/api/state``: how many UAVs it shows and how many messages the watch has accepted.

Only windows in which the snapshot shows all 20 UAVs and at least one flying count: that is
the load the issue asks about (targets: <= 5 % of a core, >= 5 Hz). Printed: a table of
medians (with p90 and max of CPU, min of the rate).

``python -m bench.liveview [--mission M] [--speedup K] [--interval S] [--logs DIR]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agent.sim.procs import unused_port
from bench.procstat import ProcSample, sample, thread_cpu

__all__ = ["Window", "main", "watch_pid"]

ROOT = Path(__file__).resolve().parent.parent
SWARM20 = ROOT / "mission_configs" / "swarm-20.yaml"
CHROMIUM = "/usr/bin/chromium"
CPU_TARGET_PCT = 5.0
RATE_TARGET_HZ = 5.0


@dataclass(frozen=True)
class Window:
    """One sampling interval."""

    wall_s: float
    cpu_pct: float
    """Watch process CPU / wall over the interval [% of one core]."""
    main_pct: float
    """Of which its main thread (the asyncio loop: decoding, frames, the web server)."""
    zenoh_pct: float
    """Of which Zenoh's threads."""
    page_hz: float
    """Frames the page drew per second over the interval."""
    messages_per_s: float
    uavs: int
    flying: int
    snapshot_bytes: int
    rss_mb: float


@dataclass
class Run:
    windows: list[Window] = field(default_factory=list)
    returncode: int | None = None
    summary: str = ""


def watch_pid(port: int, proc: Path = Path("/proc")) -> int | None:
    """The pid of the ``swarmplan watch`` serving ``port`` (from the command lines)."""
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = [a.decode() for a in (entry / "cmdline").read_bytes().split(b"\0") if a]
        except (OSError, UnicodeDecodeError):
            continue
        if "watch" in argv and "--port" in argv[:-1] and argv[argv.index("--port") + 1] == \
                str(port) and "agent" in argv:
            return int(entry.name)
    return None


def _get(url: str) -> tuple[dict[str, Any], int]:
    with urllib.request.urlopen(url + "api/state", timeout=5) as r:
        body = r.read()
    state: dict[str, Any] = json.loads(body)
    return state, len(body)


def run(mission: Path, speedup: float, interval_s: float, logs: Path, timeout_s: float) -> Run:
    from playwright.sync_api import sync_playwright

    port = unused_port()
    url = f"http://127.0.0.1:{port}/"
    cmd = [sys.executable, "-m", "agent", "sim", str(mission), "--speedup", f"{speedup:g}",
           "--watch", str(port), "--quiet", "--logs", str(logs), "--start-timeout-s", "180",
           "--duration", "600"]
    out = Run()
    with sync_playwright() as pw, open(logs / "sim-output.txt", "w") as sink:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=["--no-sandbox", "--disable-gpu", "--disable-quic"])
        page = browser.new_page(viewport={"width": 1400, "height": 800}, bypass_csp=True)
        sim = subprocess.Popen(cmd, cwd=ROOT, stdout=sink, stderr=subprocess.STDOUT)
        t0 = time.time()
        try:
            pid = None
            while pid is None or not _listening(url):
                if sim.poll() is not None or time.time() - t0 > 240:
                    raise SystemExit(f"the watch never listened; see {logs}")
                pid = watch_pid(port)
                time.sleep(0.5)
            page.goto(url)
            prev: tuple[ProcSample, float, int, int, dict[str, float]] | None = None
            while sim.poll() is None and time.time() - t0 < timeout_s:
                time.sleep(interval_s)
                s = sample(pid, time.time())
                try:
                    state, size = _get(url)
                except OSError:
                    break  # the run is ending
                frames, now_ms = page.evaluate("[window.watchStats.frames, performance.now()]")
                threads = thread_cpu(pid)
                if s is None:
                    break
                if prev is not None:
                    ps, pms, pframes, pmsgs, pthreads = prev
                    dt = s.wall_s - ps.wall_s

                    def share(group: str, now: dict[str, float] = threads,
                              then: dict[str, float] = pthreads, dt: float = dt) -> float:
                        return 100 * (now.get(group, 0.0) - then.get(group, 0.0)) / dt

                    out.windows.append(Window(
                        wall_s=s.wall_s - t0,
                        cpu_pct=100 * (s.cpu_s - ps.cpu_s) / dt,
                        main_pct=share("main"), zenoh_pct=share("zenoh"),
                        page_hz=(frames - pframes) / ((now_ms - pms) / 1000),
                        messages_per_s=(state["messages"] - pmsgs) / dt,
                        uavs=len(state["uavs"]),
                        flying=sum(u["state"] == "flying" for u in state["uavs"]),
                        snapshot_bytes=size, rss_mb=s.rss_kb / 1024))
                    w = out.windows[-1]
                    print(f"t={w.wall_s:6.0f} s  cpu {w.cpu_pct:5.2f} %  page {w.page_hz:5.1f} Hz"
                          f"  {w.messages_per_s:5.0f} msg/s  {w.uavs} UAVs, {w.flying} flying",
                          flush=True)
                prev = (s, now_ms, frames, state["messages"], threads)
            sim.wait(timeout=600)
        finally:
            if sim.poll() is None:
                sim.terminate()
                sim.wait(timeout=60)
            browser.close()
    out.returncode = sim.returncode
    out.summary = (logs / "sim-output.txt").read_text()
    return out


def _listening(url: str) -> bool:
    try:
        _get(url)
        return True
    except OSError:
        return False


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * (len(s) - 1)))]


def print_table(r: Run, title: str) -> None:
    loaded = [w for w in r.windows if w.uavs >= 20 and w.flying >= 1]
    print(f"\n{title}: {len(r.windows)} windows, {len(loaded)} with 20 UAVs shown and some "
          f"flying (sim exit {r.returncode}; load {os.getloadavg()[0]:.1f})")
    if not loaded:
        print("no loaded window")
        return
    cpu = [w.cpu_pct for w in loaded]
    hz = [w.page_hz for w in loaded]
    print(f"{'measure':<36} {'median':>8} {'p90':>8} {'max':>8} {'min':>8} {'target':>8}")
    print(f"{'watch CPU [% of a core]':<36} {statistics.median(cpu):8.2f} {_pct(cpu, 0.9):8.2f} "
          f"{max(cpu):8.2f} {min(cpu):8.2f} {'<= 5':>8}")
    print(f"{'page updates [Hz]':<36} {statistics.median(hz):8.2f} {_pct(hz, 0.9):8.2f} "
          f"{max(hz):8.2f} {min(hz):8.2f} {'>= 5':>8}")
    for name, vals in (("  of which the main thread [%]", [w.main_pct for w in loaded]),
                       ("  of which Zenoh's threads [%]", [w.zenoh_pct for w in loaded]),
                       ("messages accepted [/s]", [w.messages_per_s for w in loaded]),
                       ("snapshot size [kB]", [w.snapshot_bytes / 1000 for w in loaded]),
                       ("watch RSS [MB]", [w.rss_mb for w in loaded])):
        print(f"{name:<36} {statistics.median(vals):8.2f} {_pct(vals, 0.9):8.2f} "
              f"{max(vals):8.2f} {min(vals):8.2f} {'':>8}")
    ok = statistics.median(cpu) <= CPU_TARGET_PCT and statistics.median(hz) >= RATE_TARGET_HZ
    print(f"targets (medians): {'met' if ok else 'NOT met'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", type=Path, default=SWARM20)
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--interval", type=float, default=5.0, help="sampling period [s]")
    parser.add_argument("--logs", type=Path, default=None, help="keep the sim's logs here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="swarmplan-liveview-") as tmp:
        logs = args.logs or Path(tmp)
        logs.mkdir(parents=True, exist_ok=True)
        r = run(args.mission, args.speedup, args.interval, logs, timeout_s=900)
        print_table(r, f"Live view: {args.mission.name}, speedup {args.speedup:g}, one run")


if __name__ == "__main__":
    main()
