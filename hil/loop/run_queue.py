"""How long the host kept this thread from running although it could: its run-queue wait, and
the time the hypervisor took its CPU.

A cycle that ends late because the CPU was given to another process (a busy machine) is the
host's doing, not the device's or the bridge's; the thread's CPU time cannot tell a thread
that waited for the CPU from one that waited for a reply or a lock, the kernel's scheduler
statistics can: ``/proc/thread-self/schedstat`` holds the time on the CPU, the time spent
runnable on a run queue, and the number of times it ran. Read with ``os.pread`` on a file
opened once by the thread it describes (a few microseconds; Python has no other access to it:
``resource.getrusage`` counts switches, not the wait). Where the kernel has no such file
(another OS, scheduler statistics off) ``wait_s`` is None and callers fall back to CPU time.

In a virtual machine the hypervisor takes a virtual CPU away now and then (README: A busy
machine is not a fault): a thread on it is then neither running nor on a run queue, in the
middle of a request as likely as anywhere, and only ``/proc/stat``'s ``steal`` column, per CPU,
shows it. ``Steal`` reads
it: the raw file once a cycle (one ``pread``), parsed only for a cycle that overran, for the
CPU the thread is on (``/proc/thread-self/stat``'s ``processor``).

``Processes`` gives the same for other processes on this host, every thread of each: the
station's processes a run started itself (an emulator, the CAN hub). When such a station stops
answering while its process waits for the CPU, the host is slow, not the station silent.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

SCHEDSTAT = "/proc/thread-self/schedstat"
TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
"""``/proc/stat``'s unit (``USER_HZ``)."""


class RunQueue:
    """The calling thread's run-queue wait; open it on the thread it is to describe."""

    def __init__(self, path: str = SCHEDSTAT) -> None:
        self._fd: int | None = None
        with contextlib.suppress(OSError):
            fd = os.open(path, os.O_RDONLY)
            try:
                int(os.pread(fd, 96, 0).split()[1])
            except (OSError, IndexError, ValueError):
                os.close(fd)
            else:
                self._fd = fd

    @property
    def available(self) -> bool:
        return self._fd is not None

    def wait_s(self) -> float | None:
        """Seconds this thread has waited runnable on a run queue since it started."""
        if self._fd is None:
            return None
        return int(os.pread(self._fd, 96, 0).split()[1]) * 1e-9

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class Steal:
    """The time the hypervisor took this thread's CPU; open it on the thread it is to describe.

    ``mark()`` reads ``/proc/stat`` as it is now (kept raw); ``since_mark_s()`` the steal on the
    thread's CPU from the previous mark to now (0 without one), and marks again. Where the
    kernel has no steal column (no hypervisor that reports it, another OS) it is 0."""

    def __init__(self, stat: str = "/proc/stat", thread_stat: str = "/proc/thread-self/stat"
                 ) -> None:
        self._stat: int | None = None
        self._thread: int | None = None
        self._marked = b""
        with contextlib.suppress(OSError):
            self._stat = os.open(stat, os.O_RDONLY)
            self._thread = os.open(thread_stat, os.O_RDONLY)
        if self._stat is not None and not self._per_cpu(self._read()):
            self.close()

    def _read(self) -> bytes:
        assert self._stat is not None
        return os.pread(self._stat, 65536, 0)

    @staticmethod
    def _per_cpu(raw: bytes) -> dict[int, int]:
        """Each CPU's steal so far, in the kernel's ticks (``USER_HZ``: 100 a second)."""
        steal = {}
        for line in raw.split(b"\n"):
            if line.startswith(b"cpu") and line[3:4].isdigit():
                fields = line.split()
                if len(fields) > 8:
                    steal[int(fields[0][3:])] = int(fields[8])
        return steal

    def _cpu(self) -> int | None:
        """The CPU the thread is on (``processor``, the 39th field of its ``stat``)."""
        if self._thread is None:
            return None
        with contextlib.suppress(OSError, IndexError, ValueError):
            return int(os.pread(self._thread, 1024, 0).rsplit(b")", 1)[1].split()[36])
        return None

    def mark(self) -> None:
        if self._stat is not None:
            self._marked = self._read()

    def since_mark_s(self) -> float:
        """The steal on the thread's CPU since the last mark (every CPU's most where the
        thread's is unknown); marks again."""
        if self._stat is None:
            return 0.0
        raw = self._read()
        before, after = self._per_cpu(self._marked), self._per_cpu(raw)
        self._marked = raw
        stolen = {cpu: ticks - before.get(cpu, ticks) for cpu, ticks in after.items()}
        cpu = self._cpu()
        ticks = stolen[cpu] if cpu in stolen else max(stolen.values(), default=0)
        return max(ticks, 0) / TICKS_PER_S

    def close(self) -> None:
        for fd in (self._stat, self._thread):
            if fd is not None:
                os.close(fd)
        self._stat = self._thread = None


class Processes:
    """How long other processes (each thread of each) have waited for the CPU since ``start``.

    The kernel adds a wait to ``schedstat`` only when it ends (the thread gets the CPU), so a
    wait still going on is estimated: a thread that is runnable now (state R) and has neither
    run nor been charged a wait since the last look has been waiting since then. A thread's
    waits never add up to more than the time that passed, and the processes' figure is their
    most-waiting thread's (two threads waiting side by side are the same wait)."""

    def __init__(self, pids: Sequence[int], clock: Callable[[], float] = time.monotonic) -> None:
        self.pids = tuple(pids)
        self.clock = clock
        self._threads: dict[tuple[int, int], _Thread] = {}
        self._started = 0.0

    def start(self) -> None:
        """From now on."""
        self._threads = {}
        self._started = now = self.clock()
        for key, (_state, ran, waited) in self._read():
            self._threads[key] = _Thread(waited, ran, waited, now)

    def waited_s(self) -> float:
        """The most any thread of theirs has waited runnable since ``start`` (0 for a process
        gone, a thread new, or a kernel that does not say)."""
        now = self.clock()
        most = 0.0
        for key, (state, ran, waited) in self._read():
            t = self._threads.get(key)
            if t is None:
                self._threads[key] = _Thread(waited, ran, waited, now)
                continue
            if state == "R" and ran == t.ran and waited == t.waited:
                t.ongoing += now - t.seen
            else:
                t.ongoing = 0.0
            t.ran, t.waited, t.seen = ran, waited, now
            most = max(most, waited - t.waited_at_start + t.ongoing)
        # a wait under way at ``start`` is charged whole when it ends: never more than has passed
        return min(most, now - self._started)

    def _read(self) -> Iterator[tuple[tuple[int, int], tuple[str, float, float]]]:
        for pid in self.pids:
            with contextlib.suppress(OSError):
                for tid in os.listdir(f"/proc/{pid}/task"):
                    task = f"/proc/{pid}/task/{tid}"
                    with contextlib.suppress(OSError, IndexError, ValueError):
                        with open(f"{task}/stat", "rb") as f:
                            state = f.read().rsplit(b")", 1)[1].split()[0].decode()
                        with open(f"{task}/schedstat", "rb") as f:
                            ran, waited = f.read().split()[:2]
                        yield (pid, int(tid)), (state, int(ran) * 1e-9, int(waited) * 1e-9)


@dataclass
class _Thread:
    waited_at_start: float
    ran: float
    waited: float
    seen: float
    ongoing: float = 0.0
