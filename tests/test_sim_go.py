"""The go, as ``sim`` gives it (``swarmplan go``, the one publisher), reaches an agent's
session (real Zenoh, loopback)."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
from pathlib import Path

from agent.swarm import keys
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.decode import Decoder
from agent.swarm.messages import Go

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "mission_configs" / "paper-2uav.yaml"


async def test_the_go_arrives_on_the_missions_go_key() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    name = "paper-2uav"
    async with Bus.open(BusConfig(listen=(endpoint,))) as bus:
        sub = bus.subscribe(keys.go(name))
        proc = subprocess.Popen(
            [sys.executable, "-m", "agent", "go", str(MISSION), "--connect", endpoint,
             "--repeat-s", "1"], cwd=ROOT)
        try:
            async with asyncio.timeout(20.0):
                key, payload = await anext(aiter(sub))
        finally:
            await asyncio.to_thread(proc.wait, 30.0)
    assert proc.returncode == 0
    assert key == keys.go(name)
    assert Decoder(name).decode(key, payload) == Go(name)
