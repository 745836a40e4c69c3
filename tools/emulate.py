"""``hil emulate s7|can``: the station's emulators, standalone."""

from __future__ import annotations

import argparse

from tools import can_emulator, s7_emulator

KINDS = {"s7": s7_emulator, "can": can_emulator}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="kind", required=True, parser_class=type(parser))
    s7 = sub.add_parser("s7", help="S7-1500 IO image over Modbus/TCP (MB_SERVER)")
    s7_emulator.add_arguments(s7)
    can = sub.add_parser("can", help="transducer, IO and valve-terminal nodes on a CAN bus")
    can_emulator.add_arguments(can)


def run(args: argparse.Namespace) -> int:
    result: int = KINDS[args.kind].run(args)
    return result

