"""The swarm bus: the one module that imports zenoh, bridging its threads into asyncio.

Zenoh (1.x) has no asyncio API; its callbacks run on Zenoh's own threads. Every callback here
does only two cheap things: copy the payload out, and hand it to the event loop with
``loop.call_soon_threadsafe``. On the loop the item goes into a bounded queue; when the queue is
full the item is dropped and counted (``Bus.drops["queue_full"]``), so that a flood from a peer
can neither block Zenoh nor grow memory. Oversized payloads are dropped in the callback before
they are copied.

The session is always closed (``async with Bus.open(...)``): an unclosed session with a declared
callback subscriber hangs the interpreter at exit (FINDINGS.md).

Loss detection depends on the lost peer's *own* lease, so :class:`BusConfig` sets a short
``transport/link/tx/lease`` (default 1 s, with 4 keep-alives per lease) on every node.
"""

from __future__ import annotations

import asyncio
import json
import logging
import uuid
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar

import zenoh

from agent.errors import BusError
from agent.swarm.messages import MAX_MESSAGE_BYTES, DropCounter, RejectReason

__all__ = [
    "Bus",
    "BusConfig",
    "BusError",
    "LivelinessChange",
    "Mailbox",
    "Subscription",
    "Token",
    "new_instance_id",
]

log = logging.getLogger("agent.swarm.bus")

T = TypeVar("T")


@dataclass(frozen=True)
class BusConfig:
    """How to join the swarm's Zenoh network."""

    listen: tuple[str, ...] = ()
    """Endpoints to listen on, e.g. ``tcp/0.0.0.0:7447``."""
    connect: tuple[str, ...] = ()
    """Peers or routers to connect to, e.g. ``tcp/192.168.1.11:7447``."""
    config_file: Path | None = None
    """A Zenoh JSON5 config; the fields above and below are applied on top of it."""
    mode: Literal["peer", "router", "client"] = "peer"
    multicast_scouting: bool | None = False
    """None keeps the config file's (or Zenoh's) setting."""
    lease_s: float | None = 1.0
    """``transport/link/tx/lease``: how long this node may stay silent before its peers drop it
    [s]. None keeps the config file's value."""
    keep_alive: int = 4
    """Keep-alive messages per lease."""
    connect_retry_s: tuple[float, float] | None = (0.25, 1.0)
    """(first, longest) interval between attempts to reach a ``connect`` endpoint that is not up
    [s]; Zenoh's default (1 s growing to 4 s) would delay a join after a peer restart or a
    healed partition. None keeps the config file's setting."""
    queue_size: int = 256
    """Bound of each subscription's queue; overflow is dropped and counted."""
    max_payload_bytes: int = MAX_MESSAGE_BYTES
    """Larger samples are dropped in the Zenoh callback, before being copied."""
    open_timeout_s: float = 10.0
    shared_memory: bool | None = False
    """Zenoh's shared-memory transport. Off: the peers are other UAVs, and between agents on
    one machine (``sim``) every sample over 3 kB (a 20-UAV announcement) made the publisher
    create a 16 MB pool that every receiver mapped, +16 MB resident each. None keeps the config
    file's setting."""

    def to_zenoh(self) -> zenoh.Config:
        """The Zenoh config; raises BusError naming the problem."""
        try:
            conf = (
                zenoh.Config.from_file(str(self.config_file))
                if self.config_file is not None
                else zenoh.Config()
            )
            if self.config_file is None or self.mode != "peer":
                conf.insert_json5("mode", json.dumps(self.mode))
            if self.listen:
                conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
            if self.connect:
                conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
            if self.multicast_scouting is not None:
                conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
            if self.connect_retry_s is not None:
                first_s, longest_s = self.connect_retry_s
                retry = {
                    "period_init_ms": round(first_s * 1000),
                    "period_max_ms": round(longest_s * 1000),
                    "period_increase_factor": 2,
                }
                conf.insert_json5("connect/retry", json.dumps(retry))
            if self.shared_memory is not None:
                conf.insert_json5("transport/shared_memory/enabled",
                                  json.dumps(self.shared_memory))
            if self.lease_s is not None:
                conf.insert_json5("transport/link/tx/lease", str(round(self.lease_s * 1000)))
                conf.insert_json5("transport/link/tx/keep_alive", str(self.keep_alive))
        except (zenoh.ZError, OSError, ValueError) as exc:
            raise BusError(f"invalid Zenoh configuration: {exc}") from exc
        return conf


def new_instance_id() -> str:
    """A random id for this agent process (key chunk of its liveliness token)."""
    return uuid.uuid4().hex[:16]


@dataclass(frozen=True)
class LivelinessChange:
    """A liveliness token appeared (``alive``) or went away."""

    key: str
    alive: bool


_CLOSED = object()


class Subscription(Generic[T]):
    """An async iterator over items delivered by a Zenoh callback; ``close()`` ends it."""

    def __init__(self, bus: Bus, maxsize: int) -> None:
        self._bus = bus
        self._queue: asyncio.Queue[object] = asyncio.Queue(maxsize)
        self._zenoh: list[Any] = []
        self._declare: Callable[[Any], list[Any]] = lambda session: []
        """Declares this subscription's Zenoh subscribers on a session (again after a reopen)."""
        self._closed = False

    def _offer(self, item: object) -> None:
        """On the loop: enqueue or count the drop."""
        if self._closed:
            return
        try:
            self._queue.put_nowait(item)
        except asyncio.QueueFull:
            self._bus.drops.add(RejectReason.QUEUE_FULL)

    def close(self) -> None:
        """Undeclare the Zenoh subscriber; iteration ends after what is already queued."""
        if self._closed:
            return
        self._closed = True
        for declared in self._zenoh:
            with suppress(zenoh.ZError):  # the session may already be closed
                declared.undeclare()
        self._bus._subscriptions.discard(self)
        # Wake a waiting consumer even when the queue is full.
        while True:
            try:
                self._queue.put_nowait(_CLOSED)
                break
            except asyncio.QueueFull:
                self._queue.get_nowait()

    def __aiter__(self) -> Subscription[T]:
        return self

    async def __anext__(self) -> T:
        item = await self._queue.get()
        if item is _CLOSED:
            self._queue.put_nowait(_CLOSED)  # stay ended for any other waiter
            raise StopAsyncIteration
        return item  # type: ignore[return-value]


class Mailbox:
    """Samples buffered in a Zenoh ring channel; ``drain()`` them from the loop."""

    def __init__(self, bus: Bus, declare: Callable[[Any], Any]) -> None:
        self._bus = bus
        self._declare = declare
        self._subscriber = declare(bus._session)
        self._closed = False

    def drain(self, limit: int = 10_000) -> list[tuple[str, bytes]]:
        """Everything received since the last drain (at most ``limit``), oldest first."""
        out: list[tuple[str, bytes]] = []
        if self._closed:
            return out
        max_bytes = self._bus._config.max_payload_bytes
        while len(out) < limit:
            try:
                sample = self._subscriber.try_recv()
            except zenoh.ZError:  # the session is being replaced (reopen): its ring is gone
                break
            if sample is None:
                break
            if sample.kind != zenoh.SampleKind.PUT:
                continue
            if len(sample.payload) > max_bytes:
                self._bus.drops.add(RejectReason.OVERSIZE)
                continue
            out.append((str(sample.key_expr), sample.payload.to_bytes()))
        return out

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            with suppress(zenoh.ZError):
                self._subscriber.undeclare()
            self._bus._mailboxes.discard(self)


class Token:
    """A declared liveliness token; ``undeclare()`` withdraws it (peers see a loss at once)."""

    def __init__(self, token: Any, key: str) -> None:
        self._token = token
        self.key = key
        self._undeclared = False

    def _redeclare(self, session: Any) -> None:
        if not self._undeclared:
            self._token = session.liveliness().declare_token(self.key)

    def undeclare(self) -> None:
        if not self._undeclared:
            self._undeclared = True
            with suppress(zenoh.ZError):
                self._token.undeclare()


class Bus:
    """An open Zenoh session, used from one asyncio loop."""

    def __init__(self, session: Any, config: BusConfig, loop: asyncio.AbstractEventLoop) -> None:
        self._session = session
        self._config = config
        self._loop = loop
        self._subscriptions: set[Subscription[Any]] = set()
        self._mailboxes: set[Mailbox] = set()
        self._tokens: list[Token] = []
        self.drops = DropCounter()
        """Items dropped by the bus itself (oversize, queue full)."""
        self.reopened = 0
        """How often :meth:`reopen` replaced the session."""
        self.unpublished = 0
        """Puts lost because the session was closed (being reopened)."""

    @classmethod
    @asynccontextmanager
    async def open(cls, config: BusConfig) -> AsyncIterator[Bus]:
        """Open a session (under ``config.open_timeout_s``), and always close it on exit."""
        conf = config.to_zenoh()
        try:
            async with asyncio.timeout(config.open_timeout_s):
                session = await asyncio.to_thread(zenoh.open, conf)
        except TimeoutError:
            raise BusError(f"Zenoh session did not open within {config.open_timeout_s} s") from None
        except zenoh.ZError as exc:
            raise BusError(f"cannot open Zenoh session: {exc}") from exc
        bus = cls(session, config, asyncio.get_running_loop())
        log.info("zenoh session %s open (mode %s)", session.zid(), config.mode)
        try:
            yield bus
        finally:
            await bus._close()

    async def _close(self) -> None:
        for sub in list(self._subscriptions):
            sub.close()
        for box in list(self._mailboxes):
            box.close()
        for token in self._tokens:
            token.undeclare()
        await asyncio.to_thread(self._session.close)
        log.info("zenoh session closed")

    async def reopen(self) -> None:
        """Close the Zenoh session and open a new one, declaring every open subscription,
        mailbox and token again.

        Heals a mesh that Zenoh left half-open: after a peer was frozen for longer than the
        lease, one side can keep a transport (and the peer's token) that carries nothing, while
        the other side never sees the peer again (measured here: 1 run in 6 with 4 peers). A new
        session has a new Zenoh id, so both sides build fresh transports; the peers see this
        agent's token go and come back, like a restart.
        """
        conf = self._config.to_zenoh()
        await asyncio.to_thread(self._session.close)
        try:
            async with asyncio.timeout(self._config.open_timeout_s):
                session = await asyncio.to_thread(zenoh.open, conf)
        except TimeoutError:
            raise BusError(
                f"Zenoh session did not reopen within {self._config.open_timeout_s} s"
            ) from None
        except zenoh.ZError as exc:
            raise BusError(f"cannot reopen Zenoh session: {exc}") from exc
        self._session = session
        for sub in list(self._subscriptions):
            sub._zenoh = sub._declare(session)
        for box in list(self._mailboxes):
            box._subscriber = box._declare(session)
        for token in self._tokens:
            token._redeclare(session)
        self.reopened += 1
        log.warning("zenoh session reopened as %s", session.zid())

    @property
    def zid(self) -> str:
        return str(self._session.zid())

    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session has a transport to."""
        return [str(z) for z in self._session.info.peers_zid()]

    # --------------------------------------------------------------- the thread boundary

    def _handler(
        self, sub: Subscription[T], convert: Callable[[Any], T | None]
    ) -> Callable[[Any], None]:
        loop = self._loop
        limit = self._config.max_payload_bytes

        def on_sample(sample: Any) -> None:  # runs on a Zenoh thread: never block, never raise
            try:
                if len(sample.payload) > limit:
                    loop.call_soon_threadsafe(self.drops.add, RejectReason.OVERSIZE)
                    return
                item = convert(sample)
                if item is not None:
                    loop.call_soon_threadsafe(sub._offer, item)
            except RuntimeError:  # the loop is closed: the process is shutting down
                pass
            except Exception:  # a bug here must not kill a Zenoh thread
                log.exception("zenoh callback failed")

        return on_sample

    # --------------------------------------------------------------- API

    def publish(self, key: str, payload: bytes) -> None:
        """Put ``payload`` on ``key`` (non-blocking; Zenoh queues it).

        While :meth:`reopen` replaces the session (opening can take seconds when the peers are
        unreachable, e.g. on the cut-off side of a partition) the old one is closed: such a put
        is lost and counted in ``unpublished``, never raised (it killed the agent).
        """
        try:
            self._session.put(key, payload)
        except zenoh.ZError as exc:
            self.unpublished += 1
            log.debug("put on %s lost: %s", key, exc)

    def subscribe(
        self, *keyexprs: str, remote_only: bool = False
    ) -> Subscription[tuple[str, bytes]]:
        """Samples put on any of ``keyexprs``, as ``(key, payload)``, in one stream; deletes are
        ignored.

        With ``remote_only`` this session's own puts are not delivered back to it, so anything
        arriving under this agent's own keys was sent by another process.
        """
        sub: Subscription[tuple[str, bytes]] = Subscription(self, self._config.queue_size)

        def convert(sample: Any) -> tuple[str, bytes] | None:
            if sample.kind != zenoh.SampleKind.PUT:
                return None
            return (str(sample.key_expr), sample.payload.to_bytes())

        origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
        handler = self._handler(sub, convert)
        sub._declare = lambda session: [
            session.declare_subscriber(k, handler, allowed_origin=origin) for k in keyexprs
        ]
        sub._zenoh = sub._declare(self._session)
        self._subscriptions.add(sub)
        return sub

    def mailbox(self, keyexpr: str, capacity: int = 256, remote_only: bool = False) -> Mailbox:
        """Samples on ``keyexpr`` kept in a ring inside Zenoh, to be drained from the loop.

        For frequent, latest-value traffic (State): no Python runs per sample on Zenoh's
        threads and the loop is not woken per sample, which costs about half the CPU of
        :meth:`subscribe` per message. When the ring is full the oldest samples go.
        """
        origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY

        def declare(session: Any) -> Any:
            ring: Any = zenoh.handlers.RingChannel(capacity)
            return session.declare_subscriber(keyexpr, ring, allowed_origin=origin)

        box = Mailbox(self, declare)
        self._mailboxes.add(box)
        return box

    def declare_token(self, key: str) -> Token:
        """Declare a liveliness token, held until undeclared or the bus closes."""
        token = Token(self._session.liveliness().declare_token(key), key)
        self._tokens.append(token)
        return token

    def liveliness(self, keyexpr: str, history: bool = True) -> Subscription[LivelinessChange]:
        """Tokens matching ``keyexpr`` coming and going; with ``history`` the present ones too."""
        sub: Subscription[LivelinessChange] = Subscription(self, self._config.queue_size)

        def convert(sample: Any) -> LivelinessChange:
            return LivelinessChange(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        handler = self._handler(sub, convert)
        sub._declare = lambda session: [
            session.liveliness().declare_subscriber(keyexpr, handler, history=history)
        ]
        sub._zenoh = sub._declare(self._session)
        self._subscriptions.add(sub)
        return sub

    async def alive_keys(self, keyexpr: str, timeout_s: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens matching ``keyexpr`` now (a one-off query)."""

        def query() -> list[str]:
            replies = self._session.liveliness().get(keyexpr, timeout=timeout_s)
            return [str(r.ok.key_expr) for r in replies if r.ok is not None]

        async with asyncio.timeout(timeout_s + 1.0):
            return await asyncio.to_thread(query)
