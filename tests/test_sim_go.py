"""The go of ``sim`` over the bus reaches an agent's session (real Zenoh, loopback)."""

from __future__ import annotations

import asyncio
import importlib
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

async def test_the_go_arrives_on_the_missions_go_key() -> None:
    bus_mod: Any = importlib.import_module("agent.swarm.bus")
    keys: Any = importlib.import_module("agent.swarm.keys")
    messages: Any = importlib.import_module("agent.swarm.messages")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    async with bus_mod.Bus.open(bus_mod.BusConfig(listen=(endpoint,))) as bus:
        sub = bus.subscribe(keys.go("sim-test"))
        proc = subprocess.Popen(
            [sys.executable, "-m", "agent.sim.go", "sim-test", "--connect", endpoint], cwd=ROOT
        )
        try:
            async with asyncio.timeout(20.0):
                key, payload = await anext(aiter(sub))
        finally:
            await asyncio.to_thread(proc.wait, 30.0)
    assert proc.returncode == 0
    assert key == keys.go("sim-test")
    got = messages.Decoder("sim-test").decode(key, payload)  # the agents' own strict decoder
    assert isinstance(got, messages.Go) and got.mission == "sim-test"
