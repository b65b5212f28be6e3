"""The notify and watchdog protocol, against a real AF_UNIX datagram listener (what systemd runs).

The key property: WATCHDOG=1 pings come from the event loop, so they stop while the loop is
stuck and systemd restarts the agent.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import os
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from agent.runtime.sdnotify import Notifier, health_file_fresh, main, watchdog_interval_s


@dataclass
class Listener:
    """A NOTIFY_SOCKET stand-in: records every datagram with its arrival time."""

    address: str
    sock: socket.socket
    received: list[tuple[float, dict[str, str]]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def serve(self) -> None:
        while True:
            try:
                data = self.sock.recv(4096)
            except OSError:
                return
            if not data:
                return
            fields = dict(line.split("=", 1) for line in data.decode().splitlines())
            with self.lock:
                self.received.append((time.monotonic(), fields))

    def messages(self) -> list[tuple[float, dict[str, str]]]:
        with self.lock:
            return list(self.received)

    def pings(self) -> list[float]:
        return [t for t, f in self.messages() if f.get("WATCHDOG") == "1"]


@contextlib.contextmanager
def _listen(address: str | bytes) -> Iterator[Listener]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(address)
    name = address if isinstance(address, str) else "@" + address[1:].decode()
    listener = Listener(name, sock)
    thread = threading.Thread(target=listener.serve, daemon=True)
    thread.start()
    try:
        yield listener
    finally:
        sock.shutdown(socket.SHUT_RDWR)
        sock.close()
        thread.join(timeout=5)


@pytest.fixture
def listener() -> Iterator[Listener]:
    # A short directory: AF_UNIX socket paths are limited to 108 bytes.
    with tempfile.TemporaryDirectory(prefix="sdn") as tmp, _listen(f"{tmp}/notify.sock") as lst:
        yield lst


async def _wait_for(predicate: Callable[[], object], timeout_s: float = 10.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not predicate():
            await asyncio.sleep(0.01)


def test_interval_is_half_of_watchdog_usec_and_respects_watchdog_pid() -> None:
    pid = os.getpid()
    assert watchdog_interval_s({"WATCHDOG_USEC": "10000000"}, pid) == 5.0
    assert watchdog_interval_s({"WATCHDOG_USEC": "200000", "WATCHDOG_PID": str(pid)}, pid) == 0.1
    assert (
        watchdog_interval_s({"WATCHDOG_USEC": "200000", "WATCHDOG_PID": str(pid + 1)}, pid) is None
    )
    assert watchdog_interval_s({"WATCHDOG_USEC": "soon"}, pid) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "0"}, pid) is None
    assert watchdog_interval_s({}, pid) is None


async def test_noop_without_notify_socket(tmp_path: Path) -> None:
    notifier = Notifier.from_environ({"WATCHDOG_USEC": "200000"})
    assert not notifier.enabled
    assert notifier.watchdog_interval_s is None
    assert not notifier.ready("up")
    assert not notifier.status("epoch 1")
    assert not notifier.stopping()
    # Nothing to keep alive: the watchdog task ends at once instead of idling in the TaskGroup.
    async with asyncio.timeout(5):
        await notifier.run_watchdog()
    assert notifier.sent_count == 0


async def test_ready_status_stopping_reach_the_socket(listener: Listener) -> None:
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": listener.address})
    assert notifier.enabled
    assert notifier.ready("joined swarm")
    assert notifier.status("epoch 3: 4 members\nvehicle ok")
    assert notifier.stopping()
    await _wait_for(lambda: len(listener.messages()) == 3)
    sent = [f for _, f in listener.messages()]
    assert sent == [
        {"READY": "1", "STATUS": "joined swarm"},
        {"STATUS": "epoch 3: 4 members vehicle ok"},  # one line: systemd shows the first only
        {"STOPPING": "1"},
    ]
    notifier.close()


async def test_abstract_namespace_socket() -> None:
    name = f"\0swarmplan-test-{os.getpid()}-{time.monotonic_ns()}".encode()
    with _listen(name) as lst:
        notifier = Notifier.from_environ({"NOTIFY_SOCKET": lst.address})
        assert lst.address.startswith("@")
        assert notifier.ready()
        await _wait_for(lambda: len(lst.messages()) == 1)
        assert lst.messages()[0][1] == {"READY": "1"}
        notifier.close()


async def test_send_failure_is_counted_not_raised(tmp_path: Path) -> None:
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": str(tmp_path / "nobody-listens")})
    assert not notifier.ready()
    assert notifier.failed_count == 1


async def test_watchdog_pings_at_half_the_timeout_and_stop_while_the_loop_is_stuck(
    listener: Listener,
) -> None:
    env = {
        "NOTIFY_SOCKET": listener.address,
        "WATCHDOG_USEC": "200000",
        "WATCHDOG_PID": str(os.getpid()),
    }
    notifier = Notifier.from_environ(env)
    assert notifier.watchdog_interval_s == pytest.approx(0.1)
    interval_s = 0.1
    stall_s = 1.5  # fifteen intervals: a thread-driven watchdog would ping ~14 times in it

    async with asyncio.TaskGroup() as tg:
        task = tg.create_task(notifier.run_watchdog())
        await _wait_for(lambda: len(listener.pings()) >= 5)
        healthy = listener.pings()
        gaps = [b - a for a, b in itertools.pairwise(healthy)]
        # asyncio.sleep never returns early, so no gap is much shorter than the interval.
        assert min(gaps) >= 0.8 * interval_s

        stall_start = time.monotonic()
        time.sleep(stall_s)  # a blocking call inside the loop: what must trigger a restart
        stall_end = time.monotonic()

        await _wait_for(lambda: any(t > stall_end for t in listener.pings()))
        task.cancel()

    # A ping sent just before the stall may arrive a little late; allow a generous margin.
    during = [t for t in listener.pings() if stall_start + 0.5 < t < stall_end]
    assert during == [], f"{len(during)} pings while the event loop was blocked"
    notifier.close()


async def test_unhealthy_check_withholds_pings(listener: Listener) -> None:
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": listener.address, "WATCHDOG_USEC": "100000"})
    checks = 0

    def healthy() -> bool:
        nonlocal checks
        checks += 1
        return checks <= 3

    task = asyncio.create_task(notifier.run_watchdog(healthy))
    await _wait_for(lambda: checks >= 10)
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task
    await _wait_for(lambda: len(listener.pings()) >= 3)
    await asyncio.sleep(0.05)
    assert len(listener.pings()) == 3
    notifier.close()


async def test_health_file_is_touched_by_the_loop_and_checked(tmp_path: Path) -> None:
    health = tmp_path / "healthy"
    notifier = Notifier.from_environ({"SWARMPLAN_HEALTH_FILE": str(health)})
    notifier.health_interval_s = 0.05
    assert not notifier.enabled  # no systemd here, only the container healthcheck
    assert main(["--check", "--file", str(health)]) == 1
    task = asyncio.create_task(notifier.run_watchdog())
    await _wait_for(health.exists)
    assert main(["--check", "--file", str(health), "--max-age", "30"]) == 0
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task
    stale_s = health.stat().st_mtime + 31
    assert not health_file_fresh(health, 30.0, now_s=stale_s)
    assert health_file_fresh(health, 30.0, now_s=stale_s - 2)
    notifier.close()
    assert not health.exists()
