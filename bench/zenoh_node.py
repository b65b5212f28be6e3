"""A bare Zenoh peer with the agent's Zenoh settings, for ``bench.idle``'s mesh baseline.

It does what an idle agent does on Zenoh and nothing else: holds a liveliness token, watches
the mission's tokens, and puts one State-sized sample every idle State period. A mesh of these
shows what Zenoh itself (mostly the per-link keep-alives) costs at a given swarm size.

``python -m bench.zenoh_node --key K --listen E [--connect E ...] [--lease S]``
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Any

from agent.swarm.bus import BusConfig

__all__ = ["main"]

_STATE_BYTES = 400
"""About an idle State's encoded size [bytes]."""
_PERIOD_S = 2.0
"""The agent's idle State period [s]."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.zenoh_node", description=__doc__)
    ap.add_argument("--key", required=True, help="this node's key chunk (a UAV id)")
    ap.add_argument("--listen", required=True)
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--lease", type=float, default=1.0, help="Zenoh lease [s] (agent.lease_s)")
    a = ap.parse_args(argv)
    import zenoh  # after argparse: --help needs no Zenoh

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # close the session (FINDINGS.md)

    conf = BusConfig(listen=(a.listen,), connect=tuple(a.connect), lease_s=a.lease).to_zenoh()
    with zenoh.open(conf) as session:
        token = session.liveliness().declare_token(f"bench/alive/{a.key}")
        watch = session.liveliness().declare_subscriber("bench/alive/*", lambda _s: None,
                                                        history=True)
        states = session.declare_subscriber("bench/state/*", zenoh.handlers.RingChannel(256))
        try:
            while True:
                session.put(f"bench/state/{a.key}", b"s" * _STATE_BYTES)
                while states.try_recv() is not None:
                    pass
                time.sleep(_PERIOD_S)
        finally:
            declared: list[Any] = [states, watch, token]
            for decl in declared:
                decl.undeclare()


if __name__ == "__main__":
    raise SystemExit(main())
