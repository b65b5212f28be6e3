"""Zenoh access control for a swarm: which certificate may say what, in Zenoh's own config.

With mutual TLS every link carries the peer's certificate, whose common name is its UAV id
(``swarmplan certs``). Zenoh's ``access_control`` block then filters what each node accepts
*from* a link (ingress), by that common name:

* a UAV may put only under its own keys (``swarmplan/<mission>/{state,epoch,alloc,plan}/<uav>``,
  :mod:`agent.swarm.keys`: every member announces epochs under its own key, so that is where the
  protocol allows announcements) and declare only its own liveliness token
  (``swarmplan/<mission>/alive/<uav>/*``);
* an operator (a ground station's certificate) may put only the go (``swarmplan/<mission>/go``);
* every fleet member, operator, relay and observer may subscribe to and query the swarm's keys;
* an observer (``swarmplan watch``'s certificate) may do nothing else: no put, no token;
* a relay (``router.json5``) forwards everyone's messages, so it may put anything under
  ``swarmplan/**``: a relay's certificate is as trusted as the whole fleet.

Everything else is denied (``default_permission: deny``), so a key this module does not know
cannot be used by anyone. ``*`` stands for the mission name: one file fits every mission of the
fleet. Zenoh has no "the subject's own name" placeholder, so the rules are written out per UAV:
:func:`tls_acl_config` builds the whole session config for a fleet (``swarmplan certs
--zenoh-acl``), ``deploy/zenoh/peer-tls-acl.json5`` is its output for uav1..uav4.

The filter runs on the *receiving* node: a forged put is dropped by each peer it reaches, so a
compromised UAV cannot speak for another even if it runs a modified Zenoh. What it may still do
is say false things under its own id; the agent's decoder and epoch machine check those.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Final

from agent.swarm import keys
from agent.swarm.keys import Topic

__all__ = [
    "CREDENTIALS_DIR",
    "fleet_acl",
    "render_json5",
    "tls_acl_config",
    "write_tls_acl_config",
]

CREDENTIALS_DIR: Final = "/run/credentials/swarmplan.service"
"""Where systemd hands the unit its TLS files (``deploy/tls-credentials.conf``)."""

_READ: Final = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")
_ALL: Final = (
    "put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
)  # fmt: skip
_OWN_TOPICS: Final = (Topic.STATE, Topic.EPOCH, Topic.ALLOC, Topic.PLAN)


def _ids(values: Iterable[str], what: str) -> list[str]:
    out = [keys.validate_id(v, what) for v in values]
    if len(set(out)) != len(out):
        raise ValueError(f"{what}: duplicate ids in {out}")
    return out


def _rule(rule_id: str, flow: str, messages: Sequence[str],
          key_exprs: Sequence[str]) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": list(messages),
            "key_exprs": list(key_exprs)}


def fleet_acl(uavs: Iterable[str], operators: Iterable[str] = (),
              relays: Iterable[str] = (), observers: Iterable[str] = ()) -> dict[str, Any]:
    """The ``access_control`` block for a fleet (certificate common names = the ids given).

    Observers are only in the subject every rule of reading names: with the default denial,
    any put or token of theirs is dropped by every node it reaches.

    Raises:
        ValueError: an invalid id, a duplicate, or an id in two roles.
    """
    fleet = _ids(uavs, "uav id")
    ops = _ids(operators, "operator id")
    rel = _ids(relays, "relay id")
    obs = _ids(observers, "observer id")
    every = fleet + ops + rel + obs
    if not fleet:
        raise ValueError("uav ids: give at least one UAV id")
    if len(set(every)) != len(every):
        twice = sorted({x for x in every if every.count(x) > 1})
        raise ValueError(f"ids in more than one role: {twice}")
    swarm = keys.everything()
    rules = [
        _rule("read", "ingress", _READ, [swarm]),
        _rule("send", "egress", _ALL, [swarm]),
    ]
    subjects: list[dict[str, Any]] = [{"id": "everyone", "cert_common_names": every}]
    policies: list[dict[str, Any]] = [
        {"id": "everyone", "rules": ["read", "send"], "subjects": ["everyone"]}]
    for uav in fleet:
        rules.append(_rule(f"put-{uav}", "ingress", ["put"],
                           [keys.uav_key_any_mission(t, uav) for t in _OWN_TOPICS]))
        rules.append(_rule(f"token-{uav}", "ingress", ["liveliness_token", "reply"],
                           [keys.uav_key_any_mission(Topic.ALIVE, uav)]))
        subjects.append({"id": uav, "cert_common_names": [uav]})
        policies.append({"id": uav, "rules": [f"put-{uav}", f"token-{uav}"], "subjects": [uav]})
    if ops:
        rules.append(_rule("go", "ingress", ["put"], [keys.go_any_mission()]))
        subjects.append({"id": "operators", "cert_common_names": ops})
        policies.append({"id": "operators", "rules": ["go"], "subjects": ["operators"]})
    if rel:
        rules.append(_rule("relay", "ingress", _ALL, [swarm]))
        subjects.append({"id": "relays", "cert_common_names": rel})
        policies.append({"id": "relays", "rules": ["relay"], "subjects": ["relays"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def tls_acl_config(uavs: Sequence[str], operators: Sequence[str] = (),
                   relays: Sequence[str] = (), observers: Sequence[str] = (), *,
                   credentials_dir: str = CREDENTIALS_DIR, port: int = 7447) -> dict[str, Any]:
    """A whole peer-mode session config: ``peer-tls.json5``'s settings plus :func:`fleet_acl`.

    Every UAV listens on ``tls/0.0.0.0:<port>`` and connects to ``tls/<uav>:<port>`` of every
    fleet member (host names must resolve and match the certificates, as in peer-tls.json5).
    ``credentials_dir`` holds ``ca.pem``, ``uav.pem`` and ``uav.key``.
    """
    acl = fleet_acl(uavs, operators, relays, observers)
    cred = credentials_dir.rstrip("/")
    return {
        "mode": "peer",
        "listen": {"endpoints": [f"tls/0.0.0.0:{port}"]},
        "connect": {"endpoints": [f"tls/{u}:{port}" for u in uavs], "timeout_ms": -1,
                    "exit_on_failure": False},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "transport": {"link": {
            "protocols": ["tls"],
            "tx": {"lease": 1000},
            "tls": {
                "root_ca_certificate": f"{cred}/ca.pem",
                "listen_certificate": f"{cred}/uav.pem",
                "listen_private_key": f"{cred}/uav.key",
                "connect_certificate": f"{cred}/uav.pem",
                "connect_private_key": f"{cred}/uav.key",
                "enable_mtls": True,
                "verify_name_on_connect": True,
            },
        }},
        "access_control": acl,
    }


def render_json5(config: dict[str, Any], header: Sequence[str]) -> str:
    """``config`` as a JSON5 file (plain JSON is JSON5) under ``//`` comment lines."""
    comments = "".join(f"// {line}".rstrip() + "\n" for line in header)
    return comments + json.dumps(config, indent=2) + "\n"


def write_tls_acl_config(path: Path, uavs: Sequence[str], operators: Sequence[str] = (),
                         relays: Sequence[str] = (), observers: Sequence[str] = (), *,
                         credentials_dir: str = CREDENTIALS_DIR) -> Path:
    """Write :func:`tls_acl_config` to ``path`` (readable by all: it holds no secret)."""
    config = tls_acl_config(uavs, operators, relays, observers, credentials_dir=credentials_dir)
    roles = f"UAVs {', '.join(uavs)}"
    if operators:
        roles += f"; operators {', '.join(operators)}"
    if relays:
        roles += f"; relays {', '.join(relays)}"
    if observers:
        roles += f"; observers {', '.join(observers)}"
    header = [
        "Zenoh peer session with mutual TLS and access control, written by `swarmplan certs",
        f"--zenoh-acl` for {roles}.",
        "Each certificate (CN = id) may put only under its own keys and declare only its own",
        "liveliness token; operators may put only the go; see agent/swarm/acl.py and",
        "deploy/README.md.",
    ]
    path.write_text(render_json5(config, header), encoding="utf-8")
    return path
