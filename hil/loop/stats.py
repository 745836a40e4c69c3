"""A run's per-cycle figures: lateness, I/O, each stage's wall and CPU time, and the cause of
every overrun (the host, the garbage collector, the device, or a stage of the bridge's own)."""

from __future__ import annotations

import array
import itertools
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from hil.loop.gc_pauses import GcPauses
from hil.loop.run_queue import Scheduled, scheduled
from hil.loop.schedule import Schedule


class Samples:
    """The last ``capacity`` values of a per-cycle figure, in a preallocated ring.

    The ring is an ``array.array`` with a NumPy view on the same memory: a cycle adds a dozen
    values, and a Python float stored into an ``array`` costs half what it costs into a NumPy
    array (no scalar conversion), while the percentiles read the view without a copy."""

    def __init__(self, capacity: int = 1 << 16) -> None:
        self._ring = array.array("d", bytes(8 * capacity))
        self._capacity = capacity
        self._data: npt.NDArray[np.float64] = np.frombuffer(self._ring, dtype=np.float64)
        self._n = 0
        self.max = 0.0

    def add(self, value: float) -> None:
        self._ring[self._n % self._capacity] = value
        self._n += 1
        if value > self.max:
            self.max = value

    @property
    def count(self) -> int:
        return self._n

    def values(self, last: int | None = None) -> npt.NDArray[np.float64]:
        """The values kept (``last``: only the newest that many, in no particular order)."""
        kept = min(self._n, len(self._data))
        if last is None or last >= kept:
            return self._data[:kept]
        end = self._n % len(self._data)
        if end >= last:
            return self._data[end - last:end]
        return np.concatenate((self._data[end - last:], self._data[:end]))

    def percentile(self, q: float, last: int | None = None) -> float:
        v = self.values(last)
        return float(np.percentile(v, q)) if v.size else 0.0



def causes_line(overruns_by_cause: dict[str, int], skipped_by_cause: dict[str, int]) -> str:
    """The overruns of each cause with the slots they skipped, as one line ("none" if none)."""
    return ", ".join(f"{cause} {n} ({skipped_by_cause.get(cause, 0)} skipped)"
                     for cause, n in sorted(overruns_by_cause.items())) or "none"


class CycleStats:
    """Per-cycle figures of a run (microseconds in the report)."""

    def __init__(self) -> None:
        self.lateness = Samples()
        self.wake_return = Samples()
        """From the wake-up to the cycle's first line (the return from the wait)."""
        self.io = Samples()
        self.work = Samples()
        self.stages = StageTimes()
        self.gc = GcPauses()
        self.cycles = 0

    def report(self, schedule: Schedule, last: int | None = None) -> dict[str, Any]:
        """The figures; percentiles over the newest ``last`` cycles (all kept: None). The
        maxima are of the whole run."""
        us = 1e6
        return {
            "stages": self.stages.report(last),
            "overruns_by_cause": dict(self.stages.overruns_by_cause),
            "skipped_by_cause": dict(self.stages.skipped_by_cause),
            **self.gc.report(),
            "cycles": self.cycles,
            "slots": schedule.slot,
            "skipped_slots": schedule.skipped,
            "overruns": schedule.overruns,
            "lateness_p50_us": self.lateness.percentile(50, last) * us,
            "lateness_p99_us": self.lateness.percentile(99, last) * us,
            "lateness_max_us": self.lateness.max * us,
            "wake_return_p50_us": self.wake_return.percentile(50, last) * us,
            "wake_return_p99_us": self.wake_return.percentile(99, last) * us,
            "io_p50_us": self.io.percentile(50, last) * us,
            "io_p99_us": self.io.percentile(99, last) * us,
            "io_max_us": self.io.max * us,
            "cycle_p50_us": self.work.percentile(50, last) * us,
            "cycle_max_us": self.work.max * us,
        }


STAGES = ("read", "step", "write", "journal", "publish", "hand-off")
"""A cycle's stages in order; ``hand-off`` wakes the journal's and telemetry's threads."""
IO_STAGES = ("read", "write")
"""Stages that wait for the device: a long one with little CPU is the device (or the network,
or the host while waiting: from inside they look the same)."""
OFF_CPU = 0.5
"""A stage whose thread CPU time is below this share of its wall time was not running."""
HOST = "host"
"""The cause of an overrun the host's figures explain (its steal while the thread kept its CPU,
its run-queue wait)."""
NOT_OWN = (HOST, *IO_STAGES)
"""Causes of overruns that are not the bridge's own work: the cycle watchdog does not count
them (the host's stalls, and the device's replies, which ``io_fault_after_ms`` judges)."""
WAKE = "wake"
"""The cause of a cycle that woke late while the run-queue figures do not show its thread
waiting for the CPU (another thread of the bridge holding the interpreter, or no figures)."""


Mark = tuple[str | None, float, float, bytes | None]
"""A stage's start (None: the cycle's end): its name, wall and CPU time, schedstat raw."""


class StageSpan(NamedTuple):
    """One stage of one cycle, as the thread lived it."""

    wall: float
    cpu: float
    queued: float | None
    """Its run-queue wait (None: the kernel does not say)."""
    kept: bool
    """It never left its CPU: its timeslices unchanged, so it neither blocked nor was switched
    out (False where the kernel does not say)."""

    def host_s(self, stolen_left: float) -> float:
        """The host's share: the run-queue wait, and where the thread never left its CPU the
        steal of that CPU, at most the time it was not seen running."""
        queued = self.queued or 0.0
        if not self.kept:
            return queued
        return queued + min(stolen_left, max(self.wall - self.cpu - queued, 0.0))


class StageTimes:
    """Wall and thread-CPU time of each stage, its run-queue wait, and the cause of each
    overrun.

    ``enter(stage)`` marks a stage's start (the one before it ends there), ``end_cycle`` the
    last one's end: each reads ``time.perf_counter``, ``time.thread_time`` and the thread's
    scheduler statistics raw (``probe``: ``hil.loop.run_queue.RunQueue.raw``; none by
    default), and keeps them. ``settle`` turns a cycle's marks into its stages' figures: the
    runtime calls it in the wait for the next cycle, where the thread would spin anyway. An
    overrun is owed:

    - to the garbage collector (``gc``) when its pauses took more than ``OFF_CPU`` of the
      cycle's lateness and work together (a pause in the wait makes the cycle late);
    - for a cycle that woke late by more than its work took: to the host when the thread
      waited on the run queue for ``OFF_CPU`` of the lateness, else to ``wake``;
    - to the host when the thread's host time (``StageSpan.host_s`` of each stage, with the late
      wake-up's run-queue wait) was more than ``OFF_CPU`` of lateness and work, or when its
      longest stage is one of the bridge's own, its thread ran less than ``OFF_CPU`` of it and
      that stage's host time explains ``OFF_CPU`` of the rest;
    - to the device when the longest stage waits for it (``read``, ``write``);
    - else to that stage: the bridge's own work (an own stage that blocks is the bridge's).

    Where a figure is missing (no scheduler statistics, no steal column, a CPU unknown or
    changed) it explains nothing, so the watchdogs act as they would without attribution."""

    def __init__(self, probe: Callable[[], bytes | None] = lambda: None) -> None:
        self.probe = probe
        self.wall = {name: Samples() for name in STAGES}
        self.cpu = {name: Samples() for name in STAGES}
        self.overruns_by_cause: dict[str, int] = {}
        self.skipped_by_cause: dict[str, int] = {}
        """Slots skipped after the overruns of each cause."""
        self.last_host_s = 0.0
        """Of the last overrun, the time the host's figures explain (its late wake-up's
        run-queue wait and its stages' host shares)."""
        self._marks: list[Mark] = []
        """This cycle's marks: (the stage that starts, None at the end; wall, CPU, schedstat)."""
        self._settled: list[Mark] = []
        """The settled cycle's marks, parsed only if it overran (``spans``)."""
        self._ended: bytes | None = None
        """The scheduler statistics, raw, at the end of the cycle before the settled one."""

    def enter(self, name: str) -> None:
        self._marks.append((name, time.perf_counter(), time.thread_time(), self.probe()))

    def end_cycle(self) -> None:
        self._marks.append((None, time.perf_counter(), time.thread_time(), self.probe()))

    def settle(self) -> None:
        """The marked cycle's stages: their samples; their spans wait for ``overrun`` (on
        the usual cycle, on time, the scheduler statistics are never parsed)."""
        marks, self._marks = self._marks, []
        if not marks:
            return
        if self._settled:
            self._ended = self._settled[-1][3]
        self._settled = marks
        wall, cpu = self.wall, self.cpu
        for (name, t0, c0, _), (_, t1, c1, _) in itertools.pairwise(marks):
            if name is not None:
                wall[name].add(t1 - t0)
                cpu[name].add(c1 - c0)

    def spans(self) -> tuple[dict[str, StageSpan], float | None]:
        """The settled cycle's stages as its thread lived them, and its thread's run-queue
        wait from the end of the cycle before to its first stage (the late wake-up's)."""
        marks = self._settled
        if not marks:
            return {}, None
        scheds = [scheduled(raw) for *_, raw in marks]
        spans = {}
        for (name, t0, c0, _), (_, t1, c1, _), s0, s1 in zip(
                marks, marks[1:], scheds, scheds[1:], strict=False):
            if name is not None:
                kept = s0 is not None and s1 is not None and s0.timeslices == s1.timeslices
                spans[name] = StageSpan(t1 - t0, c1 - c0, _queued(s0, s1), kept)
        return spans, _queued(scheduled(self._ended), scheds[0])

    def overrun(self, lateness: float, skipped: int = 0, collecting: float = 0.0,
                stolen: float | None = None) -> str:
        """Count the cause of the settled cycle's overrun (see the class doc) and the slots it
        made the schedule skip; return the cause. ``collecting``: the garbage collector's pauses
        from the wait for this cycle to its end; ``stolen``: the hypervisor's steal of the
        thread's CPU over the cycle's work (None where it cannot be told)."""
        cycle, wait_queued = self.spans()
        work = sum(span.wall for span in cycle.values())
        late = max(lateness, 0.0)
        late_host = min(wait_queued or 0.0, late)
        host = {}
        stolen_left = stolen or 0.0
        for name, span in cycle.items():
            host[name] = span.host_s(stolen_left)
            stolen_left -= host[name] - (span.queued or 0.0)
        self.last_host_s = late_host + sum(host.values())
        if collecting > OFF_CPU * (late + work):
            cause = "gc"
        elif not cycle or late > work:
            cause = HOST if late_host >= OFF_CPU * late else WAKE
        elif self.last_host_s > OFF_CPU * (late + work):
            cause = HOST
        else:
            stage = max(cycle, key=lambda name: cycle[name].wall)
            span = cycle[stage]
            off_cpu = stage not in IO_STAGES and span.cpu < OFF_CPU * span.wall
            explained = host[stage] >= OFF_CPU * (span.wall - span.cpu)
            cause = HOST if off_cpu and explained else stage
        self.overruns_by_cause[cause] = self.overruns_by_cause.get(cause, 0) + 1
        self.skipped_by_cause[cause] = self.skipped_by_cause.get(cause, 0) + skipped
        return cause

    def report(self, last: int | None = None) -> dict[str, dict[str, float]]:
        us = 1e6
        return {name: {"wall_p50_us": self.wall[name].percentile(50, last) * us,
                       "wall_p99_us": self.wall[name].percentile(99, last) * us,
                       "wall_max_us": self.wall[name].max * us,
                       "cpu_p50_us": self.cpu[name].percentile(50, last) * us,
                       "cpu_p99_us": self.cpu[name].percentile(99, last) * us,
                       "cpu_max_us": self.cpu[name].max * us}
                for name in STAGES if self.wall[name].count}


def _queued(before: Scheduled | None, after: Scheduled | None) -> float | None:
    if before is None or after is None:
        return None
    return (after.waited_ns - before.waited_ns) * 1e-9
