"""The station's DBC: loading it and decoding frames to plain numbers (typed for the callers)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import cantools
from cantools.database.can import Database, Message


class DbcError(Exception):
    """The DBC file cannot be used."""


def load_dbc(path: Path) -> Database:
    try:
        db = cantools.database.load_file(str(path))
    except (OSError, cantools.database.errors.ParseError, ValueError) as exc:
        raise DbcError(f"{path}: {exc}") from None
    except Exception as exc:  # cantools raises its own assortment for a broken file
        raise DbcError(f"{path}: not a DBC file ({exc})") from None
    if not isinstance(db, Database):
        raise DbcError(f"{path}: not a CAN database")
    return db


def decode(message: Message, data: bytes) -> dict[str, float]:
    """Physical values, choices as their numbers (the range checks need numbers)."""
    return cast(dict[str, float], message.decode(data, decode_choices=False))


@dataclass(frozen=True)
class Field:
    """One signal, precomputed: where its bits are, how to scale them, its range."""

    name: str
    shift: int
    mask: int
    sign_bit: int
    """The raw value's top bit for a signed signal; 0 for an unsigned one."""
    scale: float
    offset: float
    low: float
    high: float


class Decoder:
    """One message's signals from its frame, compiled once from cantools' ``Message`` (the DBC
    stays the one source of the layouts): the frame as one little-endian integer, each signal
    shifted, masked, sign-extended, scaled and range-checked. The same values as
    ``Message.decode(data, decode_choices=False)`` (tests/test_can_frames.py compares them on
    random frames of every message); messages with a big-endian, float or multiplexed signal
    are decoded by cantools itself. ``decode`` returns the values, or a problem naming the
    first signal out of its range. Measured: X_TRANSDUCER 0.9 us against 3.1 us for cantools
    (see ``hil bench can``)."""

    def __init__(self, message: Message) -> None:
        self.message = message
        self.compiled = all(s.byte_order == "little_endian" and not s.is_float
                            and not s.is_multiplexer and s.multiplexer_ids is None
                            for s in message.signals)
        self.fields = [Field(s.name, s.start, (1 << s.length) - 1,
                             1 << (s.length - 1) if s.is_signed else 0,
                             s.scale, s.offset,
                             -math.inf if s.minimum is None else s.minimum,
                             math.inf if s.maximum is None else s.maximum)
                       for s in message.signals]

    def decode(self, data: bytes | bytearray) -> tuple[dict[str, float], str | None]:
        if not self.compiled:
            values = decode(self.message, bytes(data))
            for f in self.fields:
                v = values[f.name]
                if v < f.low or v > f.high:
                    return values, self._outside(f, v)
            return values, None
        raw = int.from_bytes(data, "little")
        values = {}
        for f in self.fields:
            v = raw >> f.shift & f.mask
            if v & f.sign_bit:
                v -= f.sign_bit << 1
            physical = v * f.scale + f.offset
            if physical < f.low or physical > f.high:
                return values, self._outside(f, physical)
            values[f.name] = physical
        return values, None

    def _outside(self, f: Field, v: float) -> str:
        m = self.message
        low = "-inf" if f.low == -math.inf else f"{f.low:g}"
        high = "inf" if f.high == math.inf else f"{f.high:g}"
        return f"frame 0x{m.frame_id:03X} {m.name}: {f.name} {v:g} outside [{low}, {high}]"
