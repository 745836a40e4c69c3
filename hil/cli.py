"""The ``hil`` command. Each subcommand lives in its own module and is imported when used."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from hil.children import die_with_parent
from hil.errors import UserError


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


# subcommand -> (module, help). The module defines add_arguments(parser) and run(args) -> int.
COMMANDS = {
    "run": ("hil.run_cmd", "run the bridge: demonstration, learning, imitation"),
    "replay": ("hil.replay_cmd", "re-run the program on a journal and confirm identical outputs"),
    "watch": ("hil.watch_cmd", "subscribe to a station's telemetry and show the live values"),
    "router": ("hil.router_cmd", "a Zenoh router for bridges and watchers on 127.0.0.1"),
    "cascade": ("hil.cascade_cmd", "step a cascade of cells through patterns, print CSV"),
    "paper": ("tools.paper", "reproduce the paper's tables and figures"),
    "bench": ("tools.bench", "benchmarks that print measured figures"),
    "emulate": ("tools.emulate", "run an emulated station: S7-1500 IO image or CAN nodes"),
    "can-hub": ("tools.can_hub", "a socketcand-protocol CAN hub on 127.0.0.1"),
    "soak": ("tools.soak", "the real-time process over and over, watching for leaks"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hil", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    die_with_parent()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result: int = importlib.import_module(args._module).run(args)
    except UserError as exc:
        print(f"hil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hil {args.command}: interrupted", file=sys.stderr)
        return 130
    return result


if __name__ == "__main__":
    sys.exit(main())
