"""The live view in a real browser, against a live swarm: headless Chromium (Debian's, driven
by Playwright; no browser download) on ``swarmplan sim ... --kill-agent uav2@6 --watch PORT``.

Asserted on the page's DOM (the map is SVG), always by waiting for a condition, never for a
time: four UAV markers appear and move; the killed UAV becomes a ghost (and ``lost`` in the
table); the epoch shown increases. Then, once the sim has ended, the ``/api/state`` snapshots
taken during the flight are checked against the simulators' ground truth (``--track``): each
reported position is where the vehicle was within one State period, and the UAVs' fates
agree with the sim's report.

``SWARMPLAN_WATCH_SCREENSHOT=docs/watch.png`` keeps the screenshot (the README's picture);
otherwise it goes to the test's temporary folder.
"""

from __future__ import annotations

import bisect
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
import urllib.request
from collections import defaultdict
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from agent.mission.config import load_mission
from tests.tls_fleet import free_port

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "mission_configs" / "paper-4uav.yaml"
CHROMIUM = "/usr/bin/chromium"
SPEEDUP = 5.0
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
WAIT_MS = 120_000

pytestmark = [
    pytest.mark.slow,
    pytest.mark.extended,
    pytest.mark.skipif(not Path(CHROMIUM).exists() and shutil.which("chromium") is None,
                       reason="Debian's chromium is not installed (.ci/run installs it: "
                              "apt-get install -y chromium)"),
]

Truth = dict[str, tuple[list[float], list[tuple[float, float, float]]]]


def read_truth(path: Path) -> Truth:
    """Per UAV, the ground truth's times and ENU positions, in time order."""
    origin = load_mission(MISSION).origin
    rows: dict[str, list[tuple[float, tuple[float, float, float]]]] = defaultdict(list)
    with path.open() as fh:
        for row in csv.DictReader(fh):
            e, n, u = pymap3d.geodetic2enu(float(row["lat"]), float(row["lon"]),
                                           float(row["alt_m"]), origin.lat, origin.lon,
                                           origin.alt)
            rows[row["uav"]].append((float(row["t_s"]), (float(e), float(n), float(u))))
    out: Truth = {}
    for uav, samples in rows.items():
        samples.sort()
        out[uav] = ([t for t, _ in samples], [p for _, p in samples])
    return out


def truth_at(truth: Truth, uav: str, t_s: float) -> tuple[float, float, float] | None:
    times, pos = truth[uav]
    i = bisect.bisect_left(times, t_s)
    if i == 0 or i >= len(times):
        return None
    (t0, p0), (t1, p1) = (times[i - 1], pos[i - 1]), (times[i], pos[i])
    f = (t_s - t0) / (t1 - t0) if t1 > t0 else 0.0
    return (p0[0] + f * (p1[0] - p0[0]), p0[1] + f * (p1[1] - p0[1]), p0[2] + f * (p1[2] - p0[2]))


def screenshot(page: Any, path: Path) -> None:
    """The page as a PNG, in 64 colours when Pillow is there (the README's copy stays small)."""
    page.screenshot(path=str(path))
    try:
        from PIL import Image
    except ImportError:
        return
    with Image.open(path) as img:
        img.convert("RGB").quantize(64).save(path, optimize=True)


def get_state(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url + "api/state", timeout=5) as r:
        body: dict[str, Any] = json.loads(r.read())
        return body


def wait_listening(url: str, sim: subprocess.Popen[str], timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            get_state(url)
            return
        except OSError:
            if sim.poll() is not None or time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_the_page_shows_the_swarm_flying_a_loss_as_a_ghost_and_new_epochs(
        tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    port = free_port()
    track, report = tmp_path / "track.csv", tmp_path / "report.json"
    shot = Path(os.environ.get("SWARMPLAN_WATCH_SCREENSHOT") or tmp_path / "watch.png")
    argv = [sys.executable, "-m", "agent", "sim", str(MISSION), "--speedup", f"{SPEEDUP:g}",
            "--kill-agent", "uav2@6", "--watch", str(port), "--track", str(track),
            "--report", str(report), "--logs", str(tmp_path / "logs"), "--quiet",
            "--duration", "200"]
    snapshots: list[dict[str, Any]] = []
    console_errors: list[str] = []
    with sync_playwright() as pw:
        # The browser first: on a loaded machine it takes longer to start than the kill
        # (6 s after the go) takes to come, and the page must see the epoch before it.
        browser = pw.chromium.launch_persistent_context(
            str(tmp_path / "chromium-profile"), executable_path=CHROMIUM, headless=True,
            args=CHROMIUM_ARGS, viewport={"width": 1400, "height": 800},
            bypass_csp=True)  # Playwright's waits evaluate JS; the page itself obeys it
        page = browser.pages[0] if browser.pages else browser.new_page()
        page.on("console", lambda m: console_errors.append(m.text)
                if m.type == "error" else None)
        sim = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
        try:
            assert sim.stdout is not None
            first = sim.stdout.readline().strip()
            url = f"http://127.0.0.1:{port}/"
            assert first == f"live view: {url}", first  # the URL is the first line
            wait_listening(url, sim)  # the sim gives its go only once the watch listens
            page.goto(url)
            # four UAV markers
            page.wait_for_function("document.querySelectorAll('#markers g.uav').length === 4",
                                   timeout=WAIT_MS)
            ids = page.eval_on_selector_all("#markers g.uav",
                                            "gs => gs.map(g => g.dataset.uav).sort()")
            assert ids == ["uav1", "uav2", "uav3", "uav4"]
            # the first epoch, then the markers move
            page.wait_for_function("+document.getElementById('epoch').dataset.epoch > 0",
                                   timeout=WAIT_MS)
            first_epoch = int(page.get_attribute("#epoch", "data-epoch") or 0)
            start = page.eval_on_selector_all(
                "#markers g.uav", "gs => Object.fromEntries(gs.map(g => [g.dataset.uav, "
                "[+g.dataset.e, +g.dataset.n]]))")
            page.wait_for_function(
                """start => [...document.querySelectorAll('#markers g.uav')].filter(g =>
                    Math.hypot(+g.dataset.e - start[g.dataset.uav][0],
                               +g.dataset.n - start[g.dataset.uav][1]) > 50).length >= 3""",
                arg=start, timeout=WAIT_MS)
            snapshots.append(get_state(url))
            # the killed agent's UAV becomes a ghost, lost in the table
            page.wait_for_selector("#ghosts g.ghost[data-uav='uav2']", timeout=WAIT_MS)
            page.wait_for_selector("#uavs tr[data-uav='uav2'][data-state='lost']",
                                   timeout=WAIT_MS)
            assert page.get_attribute("#markers g.uav[data-uav='uav2']", "class") == "uav lost"
            # and the survivors agree on a new epoch without it
            page.wait_for_function(
                f"+document.getElementById('epoch').dataset.epoch > {first_epoch}",
                timeout=WAIT_MS)
            page.wait_for_selector("#events li[data-kind='loss']", timeout=WAIT_MS)
            # the snapshot against the ground truth: sample the flight while it lasts
            while sim.poll() is None and len(snapshots) < 400:
                try:
                    snapshots.append(get_state(url))
                except OSError:
                    break  # the run is ending: its processes are being stopped
                if len(snapshots) == 8:
                    screenshot(page, shot)
                page.wait_for_timeout(500)  # pacing of the sampling only; nothing waits on it
            if not shot.exists():
                screenshot(page, shot)
            frames = page.evaluate("window.watchStats.frames")
            epochs = page.evaluate("window.watchStats.epochs")
            out, _ = sim.communicate(timeout=300)
        finally:
            if sim.poll() is None:
                sim.terminate()
                sim.wait(timeout=30)
            browser.close()
    assert frames > 20 and epochs == sorted(epochs) and len(epochs) >= 2, (frames, epochs)
    assert not [e for e in console_errors if "Content Security Policy" in e], console_errors
    assert sim.returncode == 0, out
    (tmp_path / "snapshots.json").write_text(json.dumps(snapshots))
    check_against_ground_truth(snapshots, read_truth(track), json.loads(report.read_text()))


def check_against_ground_truth(snapshots: list[dict[str, Any]], truth: Truth,
                               report: dict[str, Any]) -> None:
    """Each live UAV's reported position is where its vehicle was when that State arrived to
    within what it flies in one State period (the agent's own telemetry lag), and where it is
    at the snapshot to within that plus the State's age, which the snapshot says; the fates
    agree with the report."""
    mission = load_mission(MISSION)
    period_s = SPEEDUP / mission.agent.state_rate_hz  # one State period [mission s]
    at_arrival: list[float] = []
    at_snapshot: list[float] = []
    for snap in snapshots:
        for u in snap["uavs"]:
            if u["state"] not in ("flying", "holding", "arrived") or u["position_enu"] is None:
                continue
            arrived_t = snap["t_s"] - u["age_s"] * SPEEDUP
            then, now = truth_at(truth, u["id"], arrived_t), truth_at(truth, u["id"], snap["t_s"])
            if then is None or now is None:
                continue
            at_arrival.append(math.dist(u["position_enu"], then))
            at_snapshot.append(math.dist(u["position_enu"], now))
            allowed = mission.agent.vehicle_max_speed_m_s * period_s + 2.0
            assert at_arrival[-1] <= allowed, (u["id"], snap["t_s"], at_arrival[-1], allowed)
            age_allowed = mission.agent.vehicle_max_speed_m_s * u["age_s"] * SPEEDUP + allowed
            assert at_snapshot[-1] <= age_allowed, (u["id"], snap["t_s"], at_snapshot[-1])
    assert len(at_arrival) >= 20, at_arrival
    one_period_m = mission.scene.speed_m_s * period_s
    for name, errors in (("at the State's arrival", at_arrival), ("at the snapshot", at_snapshot)):
        errors.sort()
        median, p95 = errors[len(errors) // 2], errors[int(0.95 * (len(errors) - 1))]
        print(f"snapshot vs ground truth {name}: {len(errors)} positions, median {median:.2f} m,"
              f" p95 {p95:.2f} m, max {errors[-1]:.2f} m (one State period at cruise: "
              f"{one_period_m:.1f} m)")
    assert at_snapshot[len(at_snapshot) // 2] <= one_period_m  # the median: within one period
    last = snapshots[-1]
    lost = {f["uav"] for f in report["faults"] if f["kind"] == "kill-agent"}
    assert set(last["lost"]) == lost == {"uav2"}
    for u in last["uavs"]:
        if u["id"] not in lost:
            assert u["epoch"] == report["uavs"][u["id"]]["final_epoch"]
