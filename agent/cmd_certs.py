"""``swarmplan certs``: a development swarm CA plus a certificate and key per UAV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agent.keys import InvalidIdError

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="folder for ca.pem, ca.key, <uav>/")
    p.add_argument("--uavs", required=True, help="comma-separated UAV ids, e.g. uav1,uav2,uav3")
    p.add_argument("--days", type=int, default=365, help="validity [days] (default 365)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing CA in --out")


def run(args: argparse.Namespace) -> int:
    from agent.certs import create_pki

    uavs = [u.strip() for u in args.uavs.split(",") if u.strip()]
    if not 1 <= args.days <= 3650:
        print(f"swarmplan certs: --days {args.days} must be between 1 and 3650", file=sys.stderr)
        return 2
    try:
        pki = create_pki(args.out, uavs, days=args.days, overwrite=args.overwrite)
    except (ValueError, InvalidIdError) as exc:
        print(f"swarmplan certs: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"swarmplan certs: cannot write {args.out}: {exc}", file=sys.stderr)
        return 1
    print(f"swarm CA {pki.ca_cert}; {len(pki.uav_dirs)} UAVs: "
          + ", ".join(f"{u} -> {d}" for u, d in pki.uav_dirs.items()))
    return 0
