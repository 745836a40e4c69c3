"""``hil replay JOURNAL``: run the program again on the recorded inputs and compare.

The program is rebuilt from the profile document in the journal's header and stepped with each
record's slot, input image and commands. Its outputs and state must equal the recorded ones
exactly (floats compare bit for bit: JSON keeps repr precision). Exit 0 when every cycle
matches, 1 at the first difference (which it names), 2 for an unreadable journal.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hil import profile as profile_mod
from hil.errors import UserError
from hil.image import InputImage
from hil.journal import read
from hil.lfd import Program


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("journal", type=Path, help="a journal.jsonl written by hil run")


def _normal(value: object) -> object:
    """The JSON form, as it was written and read back (tuples become lists)."""
    return json.loads(json.dumps(value))


def run(args: argparse.Namespace) -> int:
    header, records = read(args.journal)
    try:
        profile = profile_mod.from_document(Path(header["profile_path"]), header["profile"])
    except UserError as exc:
        raise UserError(f"{args.journal}: the profile in the header: {exc}") from None
    program = Program(profile)
    cycles = 0
    for record in records:
        inputs = InputImage.from_json(record["in"])
        outputs = program.step(inputs, record["slot"], tuple(record["cmd"]))
        for what, mine, theirs in (("outputs", outputs.to_json(), record["out"]),
                                   ("state", program.snapshot(), record["state"])):
            if _normal(mine) != theirs:
                print(f"replay differs at seq {record['seq']} (slot {record['slot']}): {what}\n"
                      f"  recorded {json.dumps(theirs)}\n  replayed {json.dumps(mine)}")
                return 1
        cycles += 1
    print(f"replayed {cycles} cycles of {args.journal}: outputs and program state identical, "
          f"final phase {program.phase.name}")
    return 0
