"""Helper processes (emulators, the CAN hub, a router): started, waited for, and never orphaned.

``Child`` starts ``python -m hil.cli ARGS`` in its own session (so a Ctrl-C in the terminal
reaches only the bridge, which first writes the safe outputs and then stops its helpers), waits
a bounded time for the line that says it is ready, and keeps reading its output on a thread (a
helper that prints must never block on a full pipe; the last lines are kept for error
messages). A child started this way dies with its parent even when the parent is killed with
SIGKILL: ``HIL_PARENT_PID`` in its environment makes ``hil.cli`` ask the kernel for a
parent-death signal (``die_with_parent``).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections import deque

from hil.errors import UserError

PARENT_ENV = "HIL_PARENT_PID"
PR_SET_PDEATHSIG = 1
START_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = 5.0
LISTENING = r"listening on 127\.0\.0\.1:(\d+)"
"""The line a server helper prints once it accepts connections."""


def die_with_parent() -> None:
    """In a child started by ``Child``: SIGTERM when the parent dies; exit if it already has."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if str(os.getppid()) != parent:  # the parent died before the request took effect
        sys.exit(143)


class Child:
    def __init__(self, args: list[str], ready: str, what: str,
                 timeout_s: float = START_TIMEOUT_S) -> None:
        self.what = what
        env = {**os.environ, PARENT_ENV: str(os.getpid())}
        self.process = subprocess.Popen([sys.executable, "-m", "hil.cli", *args],
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True, start_new_session=True, env=env)
        self.lines: deque[str] = deque(maxlen=50)
        self._new: queue.Queue[str | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read, name=f"{what} output", daemon=True)
        self._reader.start()
        self.ready = self._wait_for(re.compile(ready), timeout_s)

    @property
    def pid(self) -> int:
        return self.process.pid

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))
            self._new.put(line)
        self._new.put(None)

    def _wait_for(self, ready: re.Pattern[str], timeout_s: float) -> re.Match[str]:
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._new.get(timeout=min(left, 0.2))
            except queue.Empty:
                continue
            if line is None:
                break
            if m := ready.search(line):
                return m
        self.stop()
        said = "; ".join(list(self.lines)[-3:]) or "nothing"
        raise UserError(f"the {self.what} did not start (no {ready.pattern!r} line within "
                        f"{timeout_s:g} s; it said: {said})")

    def stop(self) -> int | None:
        """SIGTERM, then SIGKILL after ``STOP_TIMEOUT_S``; the exit status."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self._reader.join(1.0)
        return self.process.returncode
