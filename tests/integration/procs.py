"""Real processes on loopback for the integration tests: the emulator, the bridge, watchers."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh

from hil import journal
from hil.telemetry import session_config

HIL = [sys.executable, "-m", "hil.cli"]

# Time limits, innermost first, so that the bridge gives up first and says why, then the test's
# wait, and pytest's timeout (pyproject.toml: 420 s) only as the last resort.
RUN_S = 150
"""``--timeout`` of a bridge running the simulated demonstration (it takes about 10 s)."""
TELEOP_RUN_S = 200
"""``--timeout`` of a bridge running the teleoperated demonstration (about 70 s)."""
MARGIN_S = 30
"""What a test waits beyond a bridge's own limit: its shutdown, the summary, the plots."""


class Process:
    """A child process whose stdout lines are collected by a thread, with bounded waits."""

    def __init__(self, args: list[str], name: str, log: Path | None = None,
                 env: dict[str, str] | None = None) -> None:
        self.name = name
        # HIL_PARENT_PID: the process dies with the test process, even a killed one
        self.popen = subprocess.Popen([*HIL, *args], stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, bufsize=1,
                                      start_new_session=True, env={
                                          **os.environ, **(env or {}),
                                          "HIL_PARENT_PID": str(os.getpid())})
        self.lines: list[str] = []
        self._new: queue.Queue[str] = queue.Queue()
        self._log = log.open("w") if log else None
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            self._new.put(line)
            if self._log:
                self._log.write(line + "\n")
                self._log.flush()

    def wait_for(self, pattern: str, timeout: float) -> re.Match[str]:
        """The first line (already seen or new) matching ``pattern``."""
        regex = re.compile(pattern)
        for line in list(self.lines):
            if m := regex.search(line):
                return m
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._new.get(timeout=0.1)
            except queue.Empty:
                if self.popen.poll() is not None and self._new.empty():
                    break
                continue
            if m := regex.search(line):
                return m
        raise AssertionError(f"{self.name}: no line matching {pattern!r} within {timeout} s; "
                             f"last lines:\n" + "\n".join(self.lines[-25:]))

    def wait(self, timeout: float) -> int:
        rc = self.popen.wait(timeout)
        self._thread.join(5)
        return rc

    def signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            os.kill(self.popen.pid, sig)

    def stop(self) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait(10)
        self._thread.join(5)
        if self._log:
            self._log.close()


def start_emulator(*args: str, port: int = 0) -> tuple[Process, int]:
    p = Process(["emulate", "s7", "--port", str(port), *args], "emulator")
    m = p.wait_for(r"listening on 127\.0\.0\.1:(\d+)", 30)
    return p, int(m.group(1))


def telemetry_endpoint(bridge: Process) -> str:
    return bridge.wait_for(r"telemetry: .* on (tcp/127\.0\.0\.1:\d+)", 60).group(1)


class Events:
    """A Zenoh subscriber in the test process: every sample of hil/<station>/**."""

    def __init__(self, endpoint: str, station: str = "*") -> None:
        self.session = zenoh.open(session_config("client", [], [endpoint]))
        self.samples: list[tuple[float, str, dict]] = []
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(f"hil/{station}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        message = json.loads(sample.payload.to_string())
        with self._lock:
            self.samples.append((time.perf_counter(), str(sample.key_expr), message))

    def of(self, kind: str) -> list[dict]:
        with self._lock:
            return [m for _, k, m in self.samples if k.endswith("/" + kind)]

    def wait_event(self, pattern: str, timeout: float, since: int = 0) -> dict:
        """The first event from number ``since`` on whose text matches ``pattern``."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for m in self.of("event")[since:]:
                if regex.search(m["text"]):
                    return m
            time.sleep(0.02)
        raise AssertionError(f"no event matching {pattern!r} within {timeout} s; events: "
                             + "; ".join(m["text"] for m in self.of("event")[-15:]))

    def count(self) -> int:
        return len(self.of("event"))

    def put(self, key: str, text: str) -> None:
        self.session.put(key, text)

    def get(self, key: str) -> dict:
        for reply in self.session.get(key, timeout=5.0):
            if reply.ok is not None:
                result: dict = json.loads(reply.ok.payload.to_string())
                return result
        raise AssertionError(f"no reply to {key}")

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


def read_journal(path: Path) -> tuple[dict, list[dict]]:
    """The header and every cycle record (checked by the journal's own reader)."""
    header, records, _ = journal.read(path)
    return header, list(records)
