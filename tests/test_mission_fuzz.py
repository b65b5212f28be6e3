"""Fuzz of the mission loader: whatever the operator's file holds, ``MissionError`` or a Mission.

Two kinds of generated input: structured mutations of the shipped missions (a value replaced by
an arbitrary YAML value, a key deleted, an unknown key added, at any depth; then dumped to YAML)
and text (arbitrary text, and the valid text with characters inserted or deleted). No exception
other than MissionError may escape; every error of a structurally valid YAML document names the
field it is about (``path: ...``), and a text that is not YAML is reported with its line and
column. The 10,000-input run of issue 7 is ``SWARMPLAN_FUZZ_EXAMPLES=10000``.
"""

from __future__ import annotations

import contextlib
import copy
import os
import re
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agent.mission.config import MissionError, parse_mission
from agent.mission.schema import MissionSpec
from tests.test_config import _paths  # every path to a value of a YAML document

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [ROOT / "mission_configs" / n for n in ("paper-2uav.yaml", "three-threats.yaml")]
TEXTS = [p.read_text() for p in SOURCES]
DOCS = [yaml.safe_load(t) for t in TEXTS]
EXAMPLES = int(os.environ.get("SWARMPLAN_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

_FIELD_RE = re.compile(r"^(?P<root>\(mission\)|[A-Za-z_][\w-]*|\[.+?\])(?:[.\[].*?)?: ")
_SYNTAX_RE = re.compile(r"^<fuzz>(:\d+:\d+)?: YAML (syntax )?error: ")

scalars = (st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats()
           | st.text(max_size=12) | st.sampled_from(["", "uav1", "top", "1e309", "-0", "nan"]))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=8), inner, max_size=3), max_leaves=12)


def _mutate(doc: Any, path: tuple[Any, ...], op: str, value: Any, new_key: str) -> Any:
    parent = doc
    for part in path[:-1]:
        parent = parent[part]
    last = path[-1]
    if op == "replace":
        parent[last] = value
    elif op == "delete":
        del parent[last]
    else:
        target = parent[last]
        if isinstance(target, dict):
            target[new_key] = value
        else:
            parent[last] = value
    return doc


def _check(text: str, known_roots: set[str], structured: bool) -> None:
    try:
        parse_mission(text, "<fuzz>")
    except MissionError as exc:
        assert exc.errors, "a MissionError without a message"
        for line in exc.errors:
            if _SYNTAX_RE.match(line) and not structured:
                continue
            if line.startswith("<fuzz>: the mission must be a YAML mapping") and not structured:
                continue
            m = _FIELD_RE.match(line)
            assert m is not None, f"error names no field: {line!r}"
            root = m["root"]
            assert root.startswith("[") or root in known_roots, f"names no known field: {line!r}"


@FUZZ
@given(which=st.integers(0, len(DOCS) - 1), choice=st.integers(0, 10**6),
       op=st.sampled_from(["replace", "delete", "add"]), value=values,
       new_key=st.text(st.characters(min_codepoint=97, max_codepoint=122), min_size=1,
                       max_size=10),
       extra=st.integers(0, 2))
def test_structured_mutations_are_reported_naming_the_field(
        which: int, choice: int, op: str, value: Any, new_key: str, extra: int) -> None:
    doc = copy.deepcopy(DOCS[which])
    roots = set(MissionSpec.model_fields) | {"(mission)", new_key}
    for i in range(1 + extra):  # one to three mutations
        paths = _paths(doc)
        if not paths:
            break
        path = paths[(choice + 7919 * i) % len(paths)]
        doc = _mutate(doc, path, op, copy.deepcopy(value), new_key)
        if not isinstance(doc, dict):
            break
    roots |= {str(k) for k in doc}  # a replaced top-level key is named as what it is
    _check(yaml.safe_dump(doc, allow_unicode=True), roots, structured=True)


@FUZZ
@given(which=st.integers(0, len(TEXTS) - 1), at=st.integers(0, 10**6),
       cut=st.integers(0, 40), insert=st.text(max_size=20), noise=st.text(max_size=200))
def test_text_mutations_and_noise_never_escape(which: int, at: int, cut: int, insert: str,
                                               noise: str) -> None:
    text = TEXTS[which]
    pos = at % (len(text) + 1)
    mutated = text[:pos] + insert + text[pos + cut:]
    roots = set(MissionSpec.model_fields) | {"(mission)"}
    for candidate in (mutated, noise):
        data = None
        with contextlib.suppress(yaml.YAMLError):
            data = yaml.safe_load(candidate)
        keys = {str(k) for k in data} if isinstance(data, dict) else set()
        _check(candidate, roots | keys, structured=False)


def test_shipped_missions_load() -> None:
    for text in TEXTS:
        parse_mission(text, "<fuzz>")
