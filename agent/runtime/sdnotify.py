"""systemd service notification (sd_notify) and watchdog, driven by the agent's event loop.

Why our own and not the ``sdnotify`` or ``systemd-python`` packages: the protocol is one
``sendto`` of ``KEY=VALUE`` lines on an ``AF_UNIX`` datagram socket named by ``$NOTIFY_SOCKET``
(``@`` prefix = abstract namespace), which the standard library does in a few lines; ``sdnotify``
is unmaintained since 2017 and has no watchdog support, ``systemd-python`` needs libsystemd
headers and a C compiler. What matters here, and neither package gives, is *where* the
watchdog ping comes from: :meth:`Notifier.run_watchdog` is a coroutine in the agent's own
TaskGroup, so a stuck event loop (a blocking call, a busy planner) stops the pings and systemd
kills and restarts the agent after ``WatchdogSec``.

The same loop can also touch a health file (``$SWARMPLAN_HEALTH_FILE``) for container
runtimes without a notify socket: the Dockerfile's HEALTHCHECK runs
``python -m agent.runtime.sdnotify --check`` which fails once the file is older than ``--max-age``.

Everything is a no-op when ``$NOTIFY_SOCKET`` (and the health file) are unset, so the runtime
calls it unconditionally.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import socket
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DEFAULT_HEALTH_INTERVAL_S",
    "HEALTH_FILE_ENV",
    "Notifier",
    "health_file_fresh",
    "watchdog_interval_s",
]

_log = logging.getLogger("agent.runtime.sdnotify")

HEALTH_FILE_ENV = "SWARMPLAN_HEALTH_FILE"
DEFAULT_HEALTH_INTERVAL_S = 5.0


def watchdog_interval_s(env: Mapping[str, str], pid: int) -> float | None:
    """The ping interval systemd asks of this process: half of ``$WATCHDOG_USEC``.

    Returns None when the watchdog is off, malformed, or meant for another process
    (``$WATCHDOG_PID`` names a different pid), as ``sd_watchdog_enabled(3)`` does.
    """
    usec_text = env.get("WATCHDOG_USEC", "")
    if not usec_text:
        return None
    watchdog_pid = env.get("WATCHDOG_PID", "")
    if watchdog_pid and watchdog_pid != str(pid):
        return None
    try:
        usec = int(usec_text)
    except ValueError:
        _log.warning("ignoring malformed WATCHDOG_USEC=%r", usec_text)
        return None
    if usec <= 0:
        return None
    return usec / 2e6


def _socket_address(notify_socket: str) -> str | bytes:
    """``$NOTIFY_SOCKET`` as an ``AF_UNIX`` address: ``@name`` is the abstract ``\\0name``."""
    if notify_socket.startswith("@"):
        return b"\0" + notify_socket[1:].encode()
    return notify_socket


@dataclass
class Notifier:
    """Tells systemd (or a container healthcheck) how the agent is doing.

    Attributes:
        notify_socket: the ``$NOTIFY_SOCKET`` address, or None when not run by systemd.
        watchdog_interval_s: seconds between WATCHDOG=1 pings [s], None when no watchdog.
        health_file: a file touched on every watchdog tick, None for none.
        health_interval_s: tick period when only the health file is kept [s].
    """

    notify_socket: str | None = None
    watchdog_interval_s: float | None = None
    health_file: Path | None = None
    health_interval_s: float = DEFAULT_HEALTH_INTERVAL_S

    def __post_init__(self) -> None:
        self._sock: socket.socket | None = None
        self.sent_count = 0  # datagrams delivered, for status displays and tests
        self.failed_count = 0  # datagrams that could not be delivered

    @classmethod
    def from_environ(cls, env: Mapping[str, str] | None = None) -> Notifier:
        """Build from ``$NOTIFY_SOCKET``, ``$WATCHDOG_USEC``, ``$WATCHDOG_PID``, health file."""
        env = os.environ if env is None else env
        notify_socket = env.get("NOTIFY_SOCKET") or None
        if notify_socket is not None and not notify_socket.startswith(("/", "@")):
            # systemd >= 254 may also hand out vsock: addresses; those are for VMs, not us.
            _log.warning("unsupported NOTIFY_SOCKET=%r; not notifying systemd", notify_socket)
            notify_socket = None
        health = env.get(HEALTH_FILE_ENV) or None
        return cls(
            notify_socket=notify_socket,
            watchdog_interval_s=watchdog_interval_s(env, os.getpid()) if notify_socket else None,
            health_file=Path(health) if health else None,
        )

    @property
    def enabled(self) -> bool:
        """True when run under systemd with a notify socket."""
        return self.notify_socket is not None

    def notify(self, **fields: str) -> bool:
        """Send one ``KEY=VALUE`` datagram; True if delivered, False if off or it failed.

        Never raises: losing a status line must not take the agent down.
        """
        if self.notify_socket is None:
            return False
        payload = "\n".join(f"{key}={value}" for key, value in fields.items()).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(payload, _socket_address(self.notify_socket))
        except OSError as exc:
            self.failed_count += 1
            _log.warning("sd_notify to %s failed: %s", self.notify_socket, exc)
            return False
        self.sent_count += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """The agent is up (Zenoh session open, token declared): systemd's start job completes."""
        if status is None:
            return self.notify(READY="1")
        return self.notify(READY="1", STATUS=status)

    def stopping(self, status: str | None = None) -> bool:
        """The agent began its graceful shutdown."""
        if status is None:
            return self.notify(STOPPING="1")
        return self.notify(STOPPING="1", STATUS=status)

    def status(self, text: str) -> bool:
        """A one-line status shown by ``systemctl status`` (epoch, members, vehicle state)."""
        return self.notify(STATUS=text.replace("\n", " "))

    def ping(self) -> bool:
        """One watchdog keep-alive (and health file touch)."""
        if self.health_file is not None:
            self._touch_health_file()
        if self.watchdog_interval_s is None:
            return False
        return self.notify(WATCHDOG="1")

    def _touch_health_file(self) -> None:
        assert self.health_file is not None
        try:
            self.health_file.touch()
        except OSError as exc:
            _log.warning("cannot touch health file %s: %s", self.health_file, exc)

    @property
    def tick_interval_s(self) -> float | None:
        """How often :meth:`run_watchdog` ticks [s], None when there is nothing to keep alive."""
        intervals = [self.watchdog_interval_s] if self.watchdog_interval_s is not None else []
        if self.health_file is not None:
            intervals.append(self.health_interval_s)
        return min(intervals) if intervals else None

    async def run_watchdog(self, healthy: Callable[[], bool] | None = None) -> None:
        """Ping from the event loop until cancelled; returns at once when nothing to ping.

        Args:
            healthy: optional check run on every tick; while it returns False no ping is
                sent, so systemd restarts an agent that is alive but no longer useful.
        """
        interval_s = self.tick_interval_s
        if interval_s is None:
            return
        _log.debug("watchdog: pinging every %.3f s", interval_s)
        while True:
            if healthy is None or healthy():
                self.ping()
            await asyncio.sleep(interval_s)

    def close(self) -> None:
        """Release the socket and remove the health file."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self.health_file is not None:
            self.health_file.unlink(missing_ok=True)


def health_file_fresh(path: Path, max_age_s: float, now_s: float | None = None) -> bool:
    """True if ``path`` exists and was touched at most ``max_age_s`` ago."""
    try:
        mtime_s = path.stat().st_mtime
    except OSError:
        return False
    return (time.time() if now_s is None else now_s) - mtime_s <= max_age_s


def main(argv: Sequence[str] | None = None) -> int:
    """Container healthcheck: exit 0 while the agent's loop keeps touching its health file."""
    parser = argparse.ArgumentParser(
        prog="python -m agent.runtime.sdnotify", description="container healthcheck for the agent"
    )
    parser.add_argument("--check", action="store_true", help="check the health file and exit")
    parser.add_argument(
        "--file", type=Path, default=None, help=f"health file (default ${HEALTH_FILE_ENV})"
    )
    parser.add_argument(
        "--max-age", type=float, default=30.0, help="seconds before stale (default 30)"
    )
    args = parser.parse_args(argv)
    if not args.check:
        parser.error("nothing to do: pass --check")
    path = args.file or (
        Path(os.environ[HEALTH_FILE_ENV]) if os.environ.get(HEALTH_FILE_ENV) else None
    )
    if path is None:
        print(f"no health file: pass --file or set {HEALTH_FILE_ENV}", file=sys.stderr)
        return 2
    if health_file_fresh(path, args.max_age):
        return 0
    print(f"unhealthy: {path} missing or older than {args.max_age:g} s", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
