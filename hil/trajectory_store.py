"""The router's store of shared trajectories (``hil router --data DIR``): a Zenoh storage.

A subscriber on ``hil/*/trajectory/**`` keeps the last sample of every key, in memory and as
one file per key under DIR (written to a temporary file, then renamed: a crash leaves the old
file or the new one, never half of one); a queryable on the same keys answers from it. Files
are read back at start, so the store survives a restart of the router. A payload that is not a
JSON object, or longer than ``MAX_BYTES``, is not kept (counted, and the key named).

Written by hand rather than with zenohd's storage manager: the Python wheel has no plugins,
and this is one subscriber, one queryable and a folder.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Callable
from pathlib import Path
from urllib.parse import quote, unquote

import zenoh

from hil.errors import UserError
from hil.lfd.shared import KEY

KEYS = f"hil/*/{KEY}/**"
MAX_BYTES = 1 << 20


class TrajectoryStore:
    def __init__(self, session: zenoh.Session, folder: Path,
                 say: Callable[[str], None] = print) -> None:
        self.folder = folder
        self.say = say
        self.refused = 0
        self._lock = threading.Lock()
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--data {folder}: cannot create it: {exc.strerror or exc}") from None
        self.samples: dict[str, bytes] = self._load()
        self._subscriber = session.declare_subscriber(KEYS, self._keep)
        self._queryable = session.declare_queryable(KEYS, self._answer)

    def _load(self) -> dict[str, bytes]:
        found: dict[str, bytes] = {}
        for path in sorted(self.folder.glob("*.json")):
            key = unquote(path.stem)
            try:
                data = path.read_bytes()
            except OSError as exc:
                self.say(f"--data {self.folder}: {path.name}: {exc.strerror or exc}; left alone")
                continue
            if zenoh.KeyExpr(KEYS).intersects(zenoh.KeyExpr(key)) and _usable(data):
                found[key] = data
            else:
                self.say(f"--data {self.folder}: {path.name} is no stored trajectory; left alone")
        return found

    def _keep(self, sample: zenoh.Sample) -> None:
        key, data = str(sample.key_expr), sample.payload.to_bytes()
        if not _usable(data):
            self.refused += 1
            self.say(f"not kept: {key}: not a JSON object of at most {MAX_BYTES} bytes")
            return
        path = self.folder / f"{quote(key, safe='')}.json"
        temporary = path.with_suffix(".tmp")
        with self._lock:
            temporary.write_bytes(data)
            os.replace(temporary, path)
            self.samples[key] = data
        self.say(f"kept {key}")

    def _answer(self, query: zenoh.Query) -> None:
        with self._lock:
            matching = [(k, v) for k, v in self.samples.items()
                        if query.key_expr.intersects(zenoh.KeyExpr(k))]
        for key, data in matching:
            query.reply(key, data, encoding=zenoh.Encoding.APPLICATION_JSON)

    def close(self) -> None:
        self._queryable.undeclare()
        self._subscriber.undeclare()


def _usable(data: bytes) -> bool:
    if len(data) > MAX_BYTES:
        return False
    try:
        return isinstance(json.loads(data), dict)
    except ValueError:
        return False
