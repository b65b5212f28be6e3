"""``swarmplan schema [--out F]``: the mission's JSON Schema, for editors.

Point an editor's YAML language server at it (``# yaml-language-server: $schema=F`` as the
first line of a mission file) to get completion and checking while typing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the sub-command's arguments."""
    parser.add_argument("--out", type=Path, metavar="F",
                        help="write the schema to F instead of standard output")


def run(args: argparse.Namespace) -> int:
    """Write the JSON Schema."""
    from agent.mission.schema import json_schema  # pydantic: not at CLI start-up

    text = json.dumps(json_schema(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        args.out.write_text(text, encoding="utf-8")
    except OSError as exc:
        print(f"swarmplan schema: cannot write {args.out}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0
