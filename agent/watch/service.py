"""One ``swarmplan watch`` process: bus, observer, frames and web server, started and stopped
together.

Start-up opens the bus as an observer and subscribes, and only then listens: whoever can
connect to the port (``sim --watch`` before its go) knows that the observer hears the swarm.
SIGINT and SIGTERM lead to one exit path: the streams end, the frame and observer tasks are
cancelled, the Zenoh session is closed (an unclosed one hangs the interpreter, FINDINGS.md),
and the web server stops under ``shutdown_timeout_s``.
"""

from __future__ import annotations

import asyncio
import logging
import math
import signal
import time
from collections.abc import Callable
from contextlib import suppress
from dataclasses import dataclass
from typing import Any

from aiohttp import web

from agent.errors import WatchError
from agent.mission.config import Mission
from agent.swarm.bus import Bus, BusConfig
from agent.watch.model import WatchModel
from agent.watch.observer import Observer
from agent.watch.picture import Clock, picture
from agent.watch.scene import scene_json
from agent.watch.server import FrameSource, WatchApp, loopback_host

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "WatchOptions", "serve"]

log = logging.getLogger("agent.watch.service")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


@dataclass(frozen=True)
class WatchOptions:
    """How to serve the live view."""

    host: str = DEFAULT_HOST
    """Address to bind; loopback unless the operator says otherwise."""
    port: int = DEFAULT_PORT
    """TCP port; 0 lets the OS choose (``ready`` is told which)."""
    rate_hz: float = 8.0
    """Frames a second on ``/api/stream``."""
    speedup: float = 1.0
    """Mission seconds per wall second (``sim --speedup``): the plan clocks run that fast."""
    clock_epoch_unix_s: float = 0.0
    """Wall instant that is ``t_s = 0`` in the JSON (``sim``'s shared clock) [s]."""
    shutdown_timeout_s: float = 3.0


async def _listen(runner: web.AppRunner, opts: WatchOptions) -> str:
    """Bind and listen; the URL (WatchError when the address cannot be bound)."""
    site = web.TCPSite(runner, opts.host, opts.port)
    try:
        await site.start()
    except OSError as exc:
        raise WatchError(f"cannot listen on {opts.host}:{opts.port}: {exc.strerror or exc}"
                         ) from exc
    host, port = runner.addresses[0][:2]
    shown = f"[{host}]" if ":" in str(host) else str(host)
    url = f"http://{shown}:{port}/"
    log.info("live view at %s", url)
    return url


async def serve(mission: Mission, bus_config: BusConfig, opts: WatchOptions,
                ready: Callable[[str], None] | None = None,
                stop: asyncio.Event | None = None) -> None:
    """Serve until ``stop`` is set, SIGINT or SIGTERM; ``ready(url)`` once listening.

    Raises:
        WatchError: the address cannot be bound.
        BusError: the Zenoh session cannot be opened.
    """
    stop = stop or asyncio.Event()
    model = WatchModel(mission.name, opts.speedup)
    clock = Clock(opts.clock_epoch_unix_s, opts.speedup)
    bus_holder: list[Bus] = []
    observer_holder: list[Observer] = []
    peers: list[Any] = [None, -math.inf]  # (count, when [monotonic s]): asked once a second
    entries: dict[str, Any] = {}  # the UAV entries of the last frame (picture.uav_picture)

    def build() -> dict[str, Any]:
        if observer_holder:
            observer_holder[0].drain()  # the States since the last frame, then the picture
        if bus_holder and time.monotonic() - peers[1] >= 1.0:
            peers[:] = [len(bus_holder[0].peers()), time.monotonic()]
        return picture(model, time.time(), clock, mission.scene.safe_distance_m,
                       peers[0] if bus_holder else None, entries)

    def idle() -> None:
        if observer_holder:
            observer_holder[0].drain()

    frames = FrameSource(build, opts.rate_hz, idle)
    app = WatchApp(frames, build, scene_json(mission), loopback_only=loopback_host(opts.host))
    runner = web.AppRunner(app.app, handle_signals=False, access_log=None,
                           shutdown_timeout=opts.shutdown_timeout_s)
    await runner.setup()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with suppress(NotImplementedError, RuntimeError):  # not the main thread (tests)
            loop.add_signal_handler(sig, stop.set)
    try:
        async with Bus.open(bus_config) as bus:
            bus_holder.append(bus)
            observer = Observer(bus, mission, model)
            observer_holder.append(observer)
            try:
                async with asyncio.TaskGroup() as tg:
                    tasks = [tg.create_task(observer.run(), name="watch-observer")]
                    await observer.started.wait()
                    # Listening means observing: ``sim --watch`` waits for the port first.
                    url = await _listen(runner, opts)
                    tasks.append(tg.create_task(frames.run(), name="watch-frames"))
                    if ready is not None:
                        ready(url)
                    await stop.wait()
                    await frames.close()
                    for task in tasks:
                        task.cancel()
            except* WatchError as group:  # the TaskGroup wraps what its body raised
                raise group.exceptions[0] from None
            bus_holder.clear()
            observer_holder.clear()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with suppress(NotImplementedError, RuntimeError):
                loop.remove_signal_handler(sig)
        try:
            async with asyncio.timeout(opts.shutdown_timeout_s + 1.0):
                await runner.cleanup()
        except TimeoutError:
            log.warning("web server did not stop within %.1f s", opts.shutdown_timeout_s)
