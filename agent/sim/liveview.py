"""``sim --watch [PORT]``: the live view (``swarmplan watch``) beside the local swarm.

The watch is one more process of the run, connected to every agent's loopback endpoint as
``swarmplan go`` is, on the run's shared clock (``--clock-epoch``, ``--speedup``), so its
``t_s`` is the ground truth's and its plan clocks run as fast as the agents'. It binds to
127.0.0.1 only. It starts first, and the go waits until it listens (it listens once it is
subscribed), so the page shows the whole flight from the first epoch: on a loaded 2-core
machine its start-up took longer than the fleet's, and the page opened after the first loss.
"""

from __future__ import annotations

import socket
from collections.abc import Iterable
from pathlib import Path
from typing import Final

__all__ = ["DEFAULT_PORT", "listening", "watch_argv", "watch_url"]

DEFAULT_PORT: Final = 8765
"""``--watch`` without a port."""


def watch_url(port: int) -> str:
    return f"http://127.0.0.1:{port}/"


def watch_argv(python: str, mission_path: Path, port: int, endpoints: Iterable[str],
               speedup: float, clock_epoch: float) -> list[str]:
    """The watch's command line for a sim run."""
    argv = [python, "-m", "agent", "watch", str(mission_path.resolve()),
            "--host", "127.0.0.1", "--port", str(port),
            "--speedup", f"{speedup:g}", "--clock-epoch", f"{clock_epoch:.6f}"]
    for endpoint in endpoints:
        argv += ["--connect", endpoint]
    return argv


def listening(port: int, timeout_s: float = 0.2) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:``port``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s):
            return True
    except OSError:
        return False
