"""Zenoh key expressions of the swarm, built in one place.

Layout (``<mission>`` is the mission name, ``<uav>`` a UAV id, ``<instance>`` a random id per
agent process, so that two processes claiming the same UAV id are told apart)::

    swarmplan/<mission>/alive/<uav>/<instance>   liveliness token of one agent
    swarmplan/<mission>/state/<uav>              periodic State
    swarmplan/<mission>/epoch/<uav>              EpochAnnounce, by the announcer <uav>
    swarmplan/<mission>/alloc/<uav>              AllocationDigest of <uav>
    swarmplan/<mission>/plan/<uav>               PlanCommit (committed trajectory) of <uav>
    swarmplan/<mission>/go                       the operator's Go

Every per-UAV key ends in the sender's id, so access control can give each UAV's certificate the
right to put only under its own keys, and the decoder can check that a message's sender matches
its key. Ids are validated: no wildcards, slashes or other Zenoh-special characters can reach a
key expression.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum

from agent.errors import InvalidIdError

__all__ = [
    "ID_PATTERN",
    "ROOT",
    "InvalidIdError",
    "ParsedKey",
    "Topic",
    "alive",
    "alive_all",
    "everything",
    "go",
    "go_any_mission",
    "id_order_key",
    "mission_all",
    "parse",
    "topic_all",
    "uav_key",
    "uav_key_any_mission",
    "validate_id",
]

ROOT = "swarmplan"
"""First chunk of every key of this project."""

ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,47}")
"""A valid mission, UAV or instance id (one key chunk)."""
_DIGITS_RE = re.compile(r"(\d+)")


class Topic(StrEnum):
    """The per-UAV message kinds; each is one key chunk."""

    ALIVE = "alive"
    STATE = "state"
    EPOCH = "epoch"
    ALLOC = "alloc"
    PLAN = "plan"


def validate_id(value: str, what: str = "id") -> str:
    """Return ``value`` if it is a safe key chunk, else raise InvalidIdError naming ``what``.

    Allowed: 1-48 characters of letters, digits, ``_``, ``.``, ``-``, starting with a letter or
    digit. This excludes ``*``, ``$``, ``?``, ``#``, ``/`` and empty chunks.
    """
    if not isinstance(value, str) or ID_PATTERN.fullmatch(value) is None:
        raise InvalidIdError(
            f"{what} {value!r} is not a valid id: use 1-48 letters, digits, '_', '.', '-' "
            "(starting with a letter or digit)"
        )
    return value


def id_order_key(uav_id: str) -> tuple[tuple[int, int | str], ...]:
    """Natural sort key of a UAV id (``uav2`` < ``uav10``): the swarm's total priority order.

    The lowest id in this order is the epoch announcer and the highest planning priority. It
    must order ids exactly as ``planners.fleet.priority_order`` does.
    """
    parts = _DIGITS_RE.split(uav_id)
    return tuple((0, int(p)) if p.isdigit() else (1, p) for p in parts if p != "")


def mission_all(mission: str) -> str:
    """Every key of one mission."""
    return f"{ROOT}/{validate_id(mission, 'mission')}/**"


def uav_key(mission: str, topic: Topic, uav: str) -> str:
    """The key ``uav`` publishes ``topic`` on (state, epoch, alloc, plan)."""
    if topic is Topic.ALIVE:
        raise ValueError("use keys.alive() for liveliness tokens")
    return f"{ROOT}/{validate_id(mission, 'mission')}/{topic.value}/{validate_id(uav, 'uav id')}"


def topic_all(mission: str, topic: Topic) -> str:
    """Every UAV's key of ``topic``."""
    suffix = "*/*" if topic is Topic.ALIVE else "*"
    return f"{ROOT}/{validate_id(mission, 'mission')}/{topic.value}/{suffix}"


def alive(mission: str, uav: str, instance: str) -> str:
    """Liveliness token key of one agent process."""
    return (
        f"{ROOT}/{validate_id(mission, 'mission')}/{Topic.ALIVE.value}/"
        f"{validate_id(uav, 'uav id')}/{validate_id(instance, 'instance id')}"
    )


def alive_all(mission: str) -> str:
    """Every agent's liveliness token of one mission."""
    return topic_all(mission, Topic.ALIVE)


def go(mission: str) -> str:
    """The operator's go."""
    return f"{ROOT}/{validate_id(mission, 'mission')}/go"


def uav_key_any_mission(topic: Topic, uav: str) -> str:
    """``uav``'s key of ``topic`` in every mission (for ALIVE: every instance too); the
    patterns of access control rules (``agent.swarm.acl``)."""
    chunk = validate_id(uav, "uav id")
    return f"{ROOT}/*/{topic.value}/{chunk}/*" if topic is Topic.ALIVE else \
        f"{ROOT}/*/{topic.value}/{chunk}"


def go_any_mission() -> str:
    """The operator's go of every mission."""
    return f"{ROOT}/*/go"


def everything() -> str:
    """Every key of this project, in every mission."""
    return f"{ROOT}/**"


@dataclass(frozen=True)
class ParsedKey:
    """A concrete key split into its parts."""

    topic: Topic | None
    """None for the mission's go key."""
    uav: str | None = None
    instance: str | None = None
    """Only liveliness keys carry the agent instance."""


def parse(mission: str, key: str) -> ParsedKey | None:
    """Split a concrete key of ``mission``; None when it is not one of this module's keys."""
    chunks = key.split("/")
    if len(chunks) < 3 or chunks[0] != ROOT or chunks[1] != mission:
        return None
    rest = chunks[2:]
    if rest == ["go"]:
        return ParsedKey(None)
    try:
        topic = Topic(rest[0])
    except ValueError:
        return None
    expected = 3 if topic is Topic.ALIVE else 2
    if len(rest) != expected or any(ID_PATTERN.fullmatch(c) is None for c in rest[1:]):
        return None
    instance = rest[2] if topic is Topic.ALIVE else None
    return ParsedKey(topic, rest[1], instance)
