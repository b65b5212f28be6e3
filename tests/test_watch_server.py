"""The live view's web server (agent.watch.server, agent.watch.service): its routes, its
guards, the push stream's rate, and a whole ``serve()`` observing a real Zenoh peer."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path
from typing import Any

import aiohttp
import pytest
from aiohttp.test_utils import TestClient, TestServer

from agent.cli.main import main
from agent.mission.config import load_mission
from agent.swarm import keys
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.keys import Topic
from agent.swarm.messages import State, Status, encode
from agent.watch.server import FrameSource, WatchApp, loopback_host
from agent.watch.service import WatchOptions, serve
from tests.tls_fleet import free_port

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "mission_configs" / "paper-4uav.yaml"


def fake_app(rate_hz: float = 20.0, loopback_only: bool = True) -> tuple[WatchApp, list[int]]:
    built = [0]

    def build() -> dict[str, Any]:
        built[0] += 1
        return {"mission": "m", "t_s": time.time(), "uavs": []}

    return WatchApp(FrameSource(build, rate_hz), build, {"mission": "m"},
                    loopback_only=loopback_only), built


async def test_routes_are_get_only_and_the_page_loads_nothing_from_elsewhere() -> None:
    app, _ = fake_app()
    async with TestClient(TestServer(app.app)) as client:
        page = await client.get("/")
        assert page.status == 200 and page.content_type == "text/html"
        html = await page.text()
        assert "/static/watch.js" in html and "http" not in html.replace(
            "http://www.w3.org/2000/svg", "")
        assert "default-src 'self'" in page.headers["Content-Security-Policy"]
        js = await client.get("/static/watch.js")
        assert js.content_type == "text/javascript"
        body = await js.text()
        assert "fetch(\"/api/mission\")" in body and "EventSource(\"/api/stream\")" in body
        for word in ("method: \"POST\"", "XMLHttpRequest", "WebSocket"):
            assert word not in body  # the page only GETs
        assert (await client.get("/static/../server.py")).status == 404
        assert (await client.get("/static/nope.js")).status == 404
        assert (await client.get("/api/mission")).content_type == "application/json"
        state = await client.get("/api/state")
        assert (await state.json())["mission"] == "m"
        for method in ("POST", "PUT", "DELETE"):
            assert (await client.request(method, "/api/state")).status == 405


async def test_a_foreign_host_name_is_refused_while_bound_to_loopback() -> None:
    app, _ = fake_app()
    async with TestClient(TestServer(app.app)) as client:
        bad = await client.get("/api/state", headers={"Host": "evil.example:8765"})
        assert bad.status == 421
        for host in ("localhost:8765", "127.0.0.1:8765", "[::1]:8765"):
            assert (await client.get("/api/state", headers={"Host": host})).status == 200
    open_app, _ = fake_app(loopback_only=False)
    async with TestClient(TestServer(open_app.app)) as client:
        ok = await client.get("/api/state", headers={"Host": "gcs.example:8765"})
        assert ok.status == 200
    assert loopback_host("127.0.0.2") and loopback_host("::1") and loopback_host("localhost")
    assert not loopback_host("0.0.0.0") and not loopback_host("192.168.1.5")


async def test_the_stream_pushes_shared_frames_at_the_rate() -> None:
    app, built = fake_app(rate_hz=20.0)
    runner = asyncio.create_task(app.frames.run())
    try:
        async with TestClient(TestServer(app.app)) as client:
            streams = [await client.get("/api/stream") for _ in range(2)]
            assert streams[0].headers["Content-Type"] == "text/event-stream"
            t0 = time.monotonic()
            frames: list[dict[str, Any]] = []
            async with asyncio.timeout(10):
                while len(frames) < 20:
                    line = (await streams[0].content.readline()).decode()
                    if line.startswith("data: "):
                        frames.append(json.loads(line[6:]))
            rate_hz = (len(frames) - 1) / (time.monotonic() - t0)
            assert rate_hz >= 10.0, rate_hz
            assert app.frames.readers == 2
            # one snapshot per frame, however many streams read it
            assert built[0] <= app.frames.frames + 1
            await app.frames.close()
            async with asyncio.timeout(5):
                assert await streams[1].content.read() is not None  # ends
    finally:
        runner.cancel()


async def test_serve_observes_a_peer_and_stops_on_request() -> None:
    mission = load_mission(MISSION)
    port = free_port()
    stop = asyncio.Event()
    urls: list[str] = []
    peer = BusConfig(listen=(f"tcp/127.0.0.1:{port}",))
    watch = BusConfig(connect=(f"tcp/127.0.0.1:{port}",))
    async with Bus.open(peer) as bus:
        task = asyncio.create_task(serve(mission, watch, WatchOptions(port=0, rate_hz=10),
                                         urls.append, stop))
        async with asyncio.timeout(20):
            while not urls:
                await asyncio.sleep(0.05)
        url = urls[0]
        assert url.startswith("http://127.0.0.1:")
        token = bus.declare_token(keys.alive(mission.name, "uav1", "i1"))
        async with aiohttp.ClientSession() as http:
            snap: dict[str, Any] = {}
            async with asyncio.timeout(20):
                seq = 0
                while not snap.get("uavs") or snap["uavs"][0]["position_enu"] is None:
                    seq += 1
                    st = State("uav1", "i1", (12.0, 34.0, 30.0), None, (1.0, 0.0, 0.0), 0.8,
                               Status.FLYING, 0, "", True, seq)
                    bus.publish(keys.uav_key(mission.name, Topic.STATE, "uav1"), encode(st))
                    bus.publish(keys.uav_key(mission.name, Topic.PLAN, "uav1"), b"{bad")
                    await asyncio.sleep(0.1)
                    async with http.get(url + "api/state") as r:
                        snap = await r.json()
            u = snap["uavs"][0]
            assert (u["id"], u["state"], u["position_enu"]) == ("uav1", "flying",
                                                                [12.0, 34.0, 30.0])
            assert u["live"] and snap["bus_peers"] == 1
            async with asyncio.timeout(10):
                while not snap["drops"]:
                    async with http.get(url + "api/state") as r:
                        snap = await r.json()
            assert snap["drops"] == {"not_json": snap["drops_total"]}
            token.undeclare()
            async with asyncio.timeout(10):
                while snap["uavs"][0]["state"] != "lost":
                    await asyncio.sleep(0.1)
                    async with http.get(url + "api/state") as r:
                        snap = await r.json()
        t0 = time.monotonic()
        stop.set()
        async with asyncio.timeout(10):
            await task
        assert time.monotonic() - t0 < 5.0


def test_watch_cli_refuses_bad_input_and_a_taken_port(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    assert main(["watch", str(MISSION), "--port", "70000"]) == 2
    assert main(["watch", str(MISSION), "--rate-hz", "0"]) == 2
    assert main(["watch", str(ROOT / "nope.yaml")]) == 2
    import socket

    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        assert main(["watch", str(MISSION), "--port", str(port), "--connect",
                     "tcp/127.0.0.1:1"]) == 1
    assert "cannot listen on 127.0.0.1" in capsys.readouterr().err
