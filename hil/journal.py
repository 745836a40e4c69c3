"""The run journal: one JSON line per cycle, enough to replay the program bit for bit.

Line 1 is a header with the profile document; every further line holds the sequence number,
the slot, the monotonic time the cycle started, the input image, the commands, the output
image and the program's state snapshot.
Floats are written with ``repr`` precision, so reading them back gives the same doubles.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from hil.errors import UserError
from hil.image import InputImage, OutputImage

FORMAT = "ipan-hil journal 1"
FLUSH_EVERY = 100


class Journal:
    def __init__(self, path: Path, profile_path: Path, document: dict[str, Any]) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] = path.open("w")
        self._file.write(json.dumps({"format": FORMAT, "profile_path": str(profile_path),
                                     "profile": document}) + "\n")
        self.seq = 0

    def append(self, slot: int, started: float, inputs: InputImage, commands: tuple[str, ...],
               outputs: OutputImage, state: dict[str, Any]) -> None:
        """``started``: when the cycle began on the monotonic clock (for the reader; replay
        does not use it)."""
        record = {"seq": self.seq, "slot": slot, "t": started, "in": inputs.to_json(),
                  "cmd": list(commands), "out": outputs.to_json(), "state": state}
        self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
        self.seq += 1
        if self.seq % FLUSH_EVERY == 0:
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def read(path: Path) -> tuple[dict[str, Any], Iterator[dict[str, Any]]]:
    """The header and an iterator over the cycle records; errors name the file and line."""
    try:
        f = path.open()
    except OSError as exc:
        raise UserError(f"{path}: cannot read the journal: {exc.strerror}") from None
    first = f.readline()
    try:
        header = json.loads(first)
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        f.close()
        raise UserError(f"{path}: line 1 is not an {FORMAT!r} header")

    def records() -> Iterator[dict[str, Any]]:
        with f:
            for number, line in enumerate(f, start=2):
                try:
                    record = json.loads(line)
                    if not isinstance(record, dict) or "in" not in record:
                        raise ValueError("not a cycle record")
                except ValueError as exc:
                    raise UserError(f"{path}: line {number}: {exc}") from None
                yield record

    return header, records()
