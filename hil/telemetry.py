"""Telemetry over Eclipse Zenoh: JSON under ``hil/<station>/...``, never blocking the cycle.

Key space (every sample is a JSON object with ``seq``, a counter per key, and ``slot``):

- ``hil/<station>/state``    per-cycle state at ``telemetry.rate_hz``: phase, positions (mm),
  valve outputs, cell outputs mu_E and mu_ctr of both cascades, fault
- ``hil/<station>/stats``    cycle statistics once a second, with ``telemetry_dropped``
- ``hil/<station>/event``    phase changes, strokes learned, faults, as they happen
- ``hil/<station>/summary``  the learned transition states and the imitation report, at the end
- ``hil/<station>/profile``  queryable: the station's profile (JSON)
- ``hil/<station>/status``   queryable: phase, fault, cycle statistics now
- ``hil/<station>/command``  subscribed: ``resume``, ``stop``, ``target x=MM``

The cycle only appends to a bounded deque (``publish``: no lock, no thread woken mid-cycle).
At the end of its work the cycle calls ``flush``, and a thread encodes and puts what is queued
while the cycle sleeps towards its next deadline, so the publisher holds the GIL when the cycle
does not need it. A full deque drops the sample and counts it; the count goes out with the
stats.

By default the session is an embedded router listening on 127.0.0.1 (port from the OS), with
multicast scouting off; a profile or ``--connect`` can point it at an existing router instead.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from hil.profile import TelemetryConfig

IDLE_WAIT_S = 0.1
LINGER_S = 0.2
Encoder = Callable[[Any], dict[str, Any]]


def session_config(mode: str, listen: Sequence[str], connect: Sequence[str]) -> zenoh.Config:
    """A loopback-only configuration: explicit endpoints, no multicast scouting."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("adminspace/enabled", "true")
    return config


def listening_locators(session: zenoh.Session, mode: str) -> list[str]:
    """The endpoints the session really listens on (port 0 resolved), from the admin space."""
    selector = f"@/{session.zid()}/{mode}"
    for reply in session.get(selector, timeout=2.0):
        if reply.ok is not None:
            info = json.loads(reply.ok.payload.to_string())
            return [str(loc) for loc in info.get("locators", [])]
    return []


class Telemetry:
    def __init__(self, config: TelemetryConfig, station: str, profile_json: dict[str, Any],
                 status: Callable[[], dict[str, Any]]) -> None:
        self.config = config
        self.prefix = f"hil/{station}"
        listen = config.listen if config.mode != "client" else ()
        self.session = zenoh.open(session_config(config.mode, listen, config.connect))
        self.endpoints = listening_locators(self.session, config.mode) if listen else []
        self._queue: deque[tuple[str, int, Any, Encoder | None]] = deque()
        self._capacity = config.queue
        self._stop = False
        self._wake = threading.Event()
        self.dropped = 0
        self.published = 0
        self._seq: dict[str, int] = {}
        # state samples may be dropped under congestion (the next one is 20 ms away); events,
        # stats and the summary are few and must arrive, so their puts wait (on this thread,
        # never on the cycle's)
        self._publishers = {
            kind: self.session.declare_publisher(
                f"{self.prefix}/{kind}", encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=(zenoh.CongestionControl.DROP if kind == "state"
                                    else zenoh.CongestionControl.BLOCK))
            for kind in ("state", "stats", "event", "summary")
        }
        profile_bytes = json.dumps(profile_json).encode()
        self._queryables = [
            self.session.declare_queryable(
                f"{self.prefix}/profile",
                lambda q: q.reply(q.key_expr, profile_bytes,
                                  encoding=zenoh.Encoding.APPLICATION_JSON)),
            self.session.declare_queryable(
                f"{self.prefix}/status",
                lambda q: q.reply(q.key_expr, json.dumps(status()).encode(),
                                  encoding=zenoh.Encoding.APPLICATION_JSON)),
        ]
        self._commands = self.session.declare_subscriber(
            f"{self.prefix}/command", zenoh.handlers.RingChannel(64))
        self._thread = threading.Thread(target=self._run, name="telemetry", daemon=True)
        self._thread.start()
        self.closed = False

    def publish(self, kind: str, payload: Any, encode: Encoder | None = None) -> None:
        """Queue one sample; never blocks.

        ``payload`` is a JSON-ready dict, or anything ``encode`` turns into one on the publisher
        thread (so the cycle hands over references instead of building the message). Nothing
        in it may be changed afterwards.
        """
        seq = self._seq.get(kind, 0)
        self._seq[kind] = seq + 1
        if len(self._queue) >= self._capacity:
            self.dropped += 1
        else:
            self._queue.append((kind, seq, payload, encode))

    def commands(self) -> tuple[str, ...]:
        """Commands received since the last call (non-blocking)."""
        received = []
        for _ in range(64):
            sample = self._commands.try_recv()
            if sample is None:
                break
            received.append(sample.payload.to_string().strip())
        return tuple(received)

    def flush(self) -> None:
        """Let the publisher thread send what is queued (call when the cycle's work is done)."""
        if self._queue:
            self._wake.set()

    def _run(self) -> None:
        while True:
            self._wake.wait(IDLE_WAIT_S)
            self._wake.clear()
            stopping = self._stop
            while self._queue:
                kind, seq, payload, encode = self._queue.popleft()
                message = encode(payload) if encode is not None else payload
                message["seq"] = seq
                try:
                    self._publishers[kind].put(json.dumps(message, separators=(",", ":")))
                    self.published += 1
                except zenoh.ZError:
                    self.dropped += 1
            if stopping:
                return

    def close(self, timeout_s: float = 5.0) -> None:
        """Send what is queued, then close the session; safe to call twice."""
        if self.closed:
            return
        self.closed = True
        self._stop = True
        self._wake.set()
        self._thread.join(timeout_s)
        time.sleep(LINGER_S)  # let the last samples leave before the links close
        self.session.close()
