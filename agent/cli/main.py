"""The ``swarmplan`` command line: one sub-command per operator task.

The commands, their options and outputs are the project's outward interface (CONTRACTS.md in
the repository; the README for users).

Each sub-command lives in its own module and is imported only when used, so that
``swarmplan --help`` stays fast and the onboard agent does not load plotting code.
Exit codes: 0 success, 2 bad input (nothing flown, nothing uploaded), 1 anything else.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

__all__ = ["build_parser", "main"]

DESCRIPTION = ("swarmplan: the onboard mission agent of a cooperative UAV swarm, and the "
               "operator's tools to check, plan and simulate its missions.")
EPILOG = ("Every command has its own --help. Exit codes: 0 success, 2 bad input (nothing "
          "flown, nothing uploaded), 1 anything else.")

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2

# name -> (module implementing it, one-line help). A module provides
# ``add_arguments(parser)`` and ``run(args) -> int``.
COMMANDS: dict[str, tuple[str | None, str]] = {
    "validate": (
        "agent.cli.validate", "check a mission YAML; print ok or every error with its field path"
    ),
    "plan": ("agent.cli.plan", "plan the mission's fleet offline exactly as the swarm would"),
    "schema": ("agent.cli.schema", "write the mission YAML's JSON Schema, for editors"),
    "sim": ("agent.cli.sim", "run a local swarm: one vehicle simulator and one agent per UAV"),
    "run": ("agent.cli.run", "the onboard agent for one UAV"),
    "go": ("agent.cli.go", "give a waiting swarm the operator's go, over Zenoh"),
    "watch": ("agent.cli.watch", "a read-only live view of a flying swarm in the browser"),
    "certs": ("agent.cli.certs", "create a swarm CA and per-UAV certificates"),
    "install-service": (
        "agent.cli.install_service",
        "install the systemd unit and its config examples (/etc/swarmplan)",
    ),
}


def _not_implemented(name: str) -> Callable[[argparse.Namespace], int]:
    def run(_: argparse.Namespace) -> int:
        print(f"swarmplan {name}: not implemented yet", file=sys.stderr)
        return EXIT_FAILURE

    return run


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarmplan", description=DESCRIPTION, epilog=EPILOG)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if module_name is None:
            p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
            p.set_defaults(func=_not_implemented(name))
            continue
        module = importlib.import_module(module_name)
        module.add_arguments(p)
        p.set_defaults(func=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
