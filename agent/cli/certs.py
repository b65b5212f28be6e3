"""``swarmplan certs``: a development swarm CA plus a certificate and key per UAV.

With ``--zenoh-acl FILE`` it also writes the fleet's Zenoh session config with mutual TLS and
access control (:mod:`agent.swarm.acl`): each certificate may put only under its own keys.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agent.swarm.keys import InvalidIdError

__all__ = ["add_arguments", "run"]


def _ids(text: str) -> list[str]:
    return [u.strip() for u in text.split(",") if u.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="folder for ca.pem, ca.key, <uav>/")
    p.add_argument("--uavs", required=True, help="comma-separated UAV ids, e.g. uav1,uav2,uav3")
    p.add_argument("--days", type=int, default=365, help="validity [days] (default 365)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing CA in --out")
    p.add_argument("--operators", default="", metavar="ID,...",
                   help="also certify these ground stations (CN = id); with --zenoh-acl they "
                        "may put only the go")
    p.add_argument("--relays", default="", metavar="ID,...",
                   help="also certify these Zenoh relays (CN = id); with --zenoh-acl they may "
                        "forward every swarm message")
    p.add_argument("--observers", default="", metavar="ID,...",
                   help="also certify these observers (CN = id), e.g. `swarmplan watch`; with "
                        "--zenoh-acl they may only subscribe: never put, never a token")
    p.add_argument("--zenoh-acl", type=Path, default=None, metavar="FILE.json5",
                   help="write the fleet's Zenoh config (mutual TLS + access control: each UAV "
                        "may put only under its own keys) to this file")
    p.add_argument("--credentials-dir", default=None, metavar="DIR",
                   help="where --zenoh-acl's config finds ca.pem, uav.pem, uav.key (default "
                        "/run/credentials/swarmplan.service, the systemd credentials)")


def run(args: argparse.Namespace) -> int:
    from agent.swarm.acl import CREDENTIALS_DIR, fleet_acl, write_tls_acl_config
    from agent.swarm.certs import create_pki

    uavs, operators, relays = _ids(args.uavs), _ids(args.operators), _ids(args.relays)
    observers = _ids(args.observers)
    if not 1 <= args.days <= 3650:
        print(f"swarmplan certs: --days {args.days} must be between 1 and 3650", file=sys.stderr)
        return 2
    try:
        if args.zenoh_acl is not None or operators or relays or observers:
            # every id valid and in one role, before anything is written
            fleet_acl(uavs, operators, relays, observers)
        pki = create_pki(args.out, [*uavs, *operators, *relays, *observers], days=args.days,
                         overwrite=args.overwrite)
    except (ValueError, InvalidIdError) as exc:
        print(f"swarmplan certs: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"swarmplan certs: cannot write {args.out}: {exc}", file=sys.stderr)
        return 1
    print(f"swarm CA {pki.ca_cert}; {len(pki.uav_dirs)} UAVs: "
          + ", ".join(f"{u} -> {d}" for u, d in pki.uav_dirs.items()))
    if args.zenoh_acl is not None:
        try:
            write_tls_acl_config(args.zenoh_acl, uavs, operators, relays, observers,
                                 credentials_dir=args.credentials_dir or CREDENTIALS_DIR)
        except OSError as exc:
            print(f"swarmplan certs: cannot write {args.zenoh_acl}: {exc}", file=sys.stderr)
            return 1
        print(f"Zenoh config with access control: {args.zenoh_acl}")
    return 0
