"""The station's DBC: loading it and decoding frames to plain numbers (typed for the callers)."""

from __future__ import annotations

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
