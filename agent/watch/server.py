"""The live view's web server (aiohttp): the page, one snapshot, and a push stream.

======================  ====================================================================
``GET /``               the page (``static/index.html``; its script and style beside it)
``GET /api/mission``    the mission's geometry in ENU metres (:mod:`agent.watch.scene`)
``GET /api/state``      one snapshot (:mod:`agent.watch.picture`)
``GET /api/stream``     Server-Sent Events: one ``data:`` line of that snapshot per frame,
                        ``rate_hz`` frames a second (gzip, flushed per frame, when the
                        client accepts it)
======================  ====================================================================

Read-only: there is no route but these GETs, and nothing in this process can put on the bus.
Safe by default: the command binds to 127.0.0.1; while bound to a loopback address, a request
whose ``Host`` is not a loopback name is refused (a web page elsewhere cannot read the swarm
through the operator's browser by DNS rebinding); the page loads nothing from elsewhere
(``Content-Security-Policy: default-src 'self'``).

Frames are built once per period by one task and shared by every stream, so a second browser
costs a write, not a snapshot; with no stream open none is built at all.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import logging
import time
import zlib
from collections.abc import Awaitable, Callable
from importlib import resources
from typing import Any, Final

from aiohttp import web

__all__ = ["FrameSource", "WatchApp", "loopback_host"]

log = logging.getLogger("agent.watch.server")

STATIC: Final = ("index.html", "watch.js", "watch.css")
"""The page's files (package data of ``agent.watch``)."""
_TYPES: Final = {".html": "text/html", ".js": "text/javascript", ".css": "text/css"}
_HEADERS: Final = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; "
                               "style-src 'self'; script-src 'self'; connect-src 'self'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}
_LOOPBACK_NAMES: Final = {"localhost", "ip6-localhost"}


def loopback_host(host: str) -> bool:
    """Whether ``host`` (a name or address, no port) is this machine's loopback."""
    name = host.strip("[]").lower()
    if name in _LOOPBACK_NAMES or name.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def _host_of(header: str) -> str:
    """The host part of a ``Host`` header (``[::1]:8765``, ``127.0.0.1:8765``, ``name``)."""
    if header.startswith("["):
        return header[1:header.find("]")] if "]" in header else header
    return header.rsplit(":", 1)[0] if header.count(":") == 1 else header


class FrameSource:
    """The latest snapshot as JSON text, rebuilt every ``1 / rate_hz`` by :meth:`run` while a
    stream reads it; otherwise ``idle()`` is called at that rate instead (the observer keeps
    its States' ring drained, for nothing but the cost of decoding)."""

    def __init__(self, build: Callable[[], dict[str, Any]], rate_hz: float,
                 idle: Callable[[], None] | None = None) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self._build = build
        self._idle = idle
        self.period_s = 1.0 / rate_hz
        self.text = ""
        self.frames = 0
        self.readers = 0
        """Streams reading the frames now."""
        self.closed = False
        self._new = asyncio.Condition()

    def render(self) -> str:
        return json.dumps(self._build(), separators=(",", ":"), allow_nan=False,
                          check_circular=False)

    async def next_frame(self, after: int) -> tuple[int, str | None]:
        """The first frame after frame number ``after``: (its number, its text); text None
        once closed."""
        async with self._new:
            await self._new.wait_for(lambda: self.frames > after or self.closed)
            return self.frames, None if self.closed else self.text

    async def close(self) -> None:
        """End every stream (at shutdown, so none holds the server up)."""
        async with self._new:
            self.closed = True
            self._new.notify_all()

    async def run(self) -> None:
        """Rebuild at the rate until cancelled; a frame is never late by more than a period."""
        next_s = time.monotonic()
        while True:
            if self.readers == 0 and self._idle is not None:
                self._idle()
                next_s = max(next_s + self.period_s, time.monotonic())
                await asyncio.sleep(next_s - time.monotonic())
                continue
            text = self.render()
            async with self._new:
                self.text = text
                self.frames += 1
                self._new.notify_all()
            next_s = max(next_s + self.period_s, time.monotonic())
            await asyncio.sleep(next_s - time.monotonic())


class WatchApp:
    """The aiohttp application over a snapshot builder and the mission's geometry."""

    def __init__(self, frames: FrameSource, build: Callable[[], dict[str, Any]],
                 scene: dict[str, Any], *, loopback_only: bool) -> None:
        self.frames = frames
        self._build = build
        self._scene = json.dumps(scene, separators=(",", ":"))
        self._loopback_only = loopback_only
        self.app = web.Application(middlewares=[self._guard])
        self.app.router.add_get("/", self._index)
        self.app.router.add_get("/static/{name}", self._static)
        self.app.router.add_get("/api/mission", self._mission)
        self.app.router.add_get("/api/state", self._state)
        self.app.router.add_get("/api/stream", self._stream)
        self._assets = {name: resources.files("agent.watch").joinpath("static", name)
                        .read_bytes() for name in STATIC}

    @web.middleware
    async def _guard(self, request: web.Request,
                     handler: Callable[[web.Request], Awaitable[web.StreamResponse]],
                     ) -> web.StreamResponse:
        if self._loopback_only and not loopback_host(_host_of(request.host)):
            raise web.HTTPMisdirectedRequest(text="this live view answers only to a loopback "
                                                  "host name (bound to loopback)\n")
        response = await handler(request)
        if not response.prepared:
            response.headers.update(_HEADERS)
        return response

    async def _index(self, _: web.Request) -> web.Response:
        return web.Response(body=self._assets["index.html"], content_type="text/html",
                            charset="utf-8")

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        if name not in self._assets:
            raise web.HTTPNotFound()
        ext = name[name.rfind("."):]
        return web.Response(body=self._assets[name], content_type=_TYPES[ext], charset="utf-8")

    async def _mission(self, _: web.Request) -> web.Response:
        return web.Response(text=self._scene, content_type="application/json")

    async def _state(self, _: web.Request) -> web.Response:
        return web.Response(text=json.dumps(self._build(), separators=(",", ":"),
                                            allow_nan=False), content_type="application/json")

    async def _stream(self, request: web.Request) -> web.StreamResponse:
        gzip = "gzip" in request.headers.get("Accept-Encoding", "")
        headers = {**_HEADERS, "Content-Type": "text/event-stream", "X-Accel-Buffering": "no"}
        if gzip:
            headers["Content-Encoding"] = "gzip"
        # One gzip stream per client, flushed after every frame: a frame is mostly the one
        # before it, so 15 kB (20 UAVs) go out as about 1 kB, for 50 us at level 1. Sending
        # the plain frames was the largest cost in a profile of the watch at 20 UAVs.
        packer = zlib.compressobj(1, zlib.DEFLATED, 31) if gzip else None

        def pack(text: str) -> bytes:
            data = text.encode()
            return data if packer is None else packer.compress(data) + packer.flush(
                zlib.Z_SYNC_FLUSH)

        response = web.StreamResponse(headers=headers)
        await response.prepare(request)
        self.frames.readers += 1
        seen = 0
        try:
            await response.write(pack(f"retry: {round(self.frames.period_s * 1000 * 5)}\n\n"))
            while True:
                seen, text = await self.frames.next_frame(seen)
                if text is None:
                    break
                await response.write(pack(f"id: {seen}\ndata: {text}\n\n"))
            if packer is not None:
                await response.write(packer.flush())
        except ConnectionResetError:
            pass  # the browser went away
        finally:
            self.frames.readers -= 1
        with contextlib.suppress(ConnectionResetError, RuntimeError):
            await response.write_eof()
        return response
