"""A run's per-cycle figures: lateness, I/O, each stage's wall and CPU time, and the cause of
every overrun (the host, the garbage collector, the device, or a stage of the bridge's own)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import numpy.typing as npt

from hil.loop.gc_pauses import GcPauses
from hil.loop.schedule import Schedule


class Samples:
    """The last ``capacity`` values of a per-cycle figure, in a preallocated ring."""

    def __init__(self, capacity: int = 1 << 16) -> None:
        self._data: npt.NDArray[np.float64] = np.zeros(capacity)
        self._n = 0
        self.max = 0.0

    def add(self, value: float) -> None:
        self._data[self._n % len(self._data)] = value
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
NOT_OWN = ("host", *IO_STAGES)
"""Causes of overruns that are not the bridge's own work: the cycle watchdog does not count
them (the host's stalls, and the device's replies, which ``io_fault_after_ms`` judges)."""


class StageTimes:
    """Wall and thread-CPU time of each stage, and the cause of each overrun.

    ``enter(stage)`` closes the stage before it; ``end_cycle`` the last one. Both read
    ``time.perf_counter`` and ``time.thread_time``. An overrun is owed to the garbage collector
    (``gc``) when its pauses took more than ``OFF_CPU`` of the cycle's lateness and work
    together (a pause in the wait makes the cycle late); to the host when the cycle woke late
    by more than its work took, or when the thread waited on the CPU's run queue or had its
    CPU taken by the hypervisor (``hil.loop.run_queue``) for more than ``OFF_CPU`` of lateness
    and work, or when its longest stage is one of the bridge's own, its thread ran for less
    than ``OFF_CPU`` of it and the run-queue wait explains the rest (where the kernel tells
    none: it is taken to); to the device when the longest stage waits for it (``read``,
    ``write``); else to that stage: the bridge's own work (an own stage that blocks is the
    bridge's)."""

    def __init__(self) -> None:
        self.wall = {name: Samples() for name in STAGES}
        self.cpu = {name: Samples() for name in STAGES}
        self.overruns_by_cause: dict[str, int] = {}
        self.skipped_by_cause: dict[str, int] = {}
        """Slots skipped after the overruns of each cause."""
        self._current: str | None = None
        self._t0 = self._c0 = 0.0
        self._cycle: dict[str, tuple[float, float]] = {}

    def enter(self, name: str) -> None:
        now, cpu = time.perf_counter(), time.thread_time()
        self._close(now, cpu)
        self._current, self._t0, self._c0 = name, now, cpu

    def end_cycle(self) -> None:
        self._close(time.perf_counter(), time.thread_time())
        self._current = None

    def _close(self, now: float, cpu: float) -> None:
        name = self._current
        if name is not None:
            wall, used = now - self._t0, cpu - self._c0
            self.wall[name].add(wall)
            self.cpu[name].add(used)
            self._cycle[name] = (wall, used)

    def overrun(self, lateness: float, skipped: int = 0, collecting: float = 0.0,
                queued: float | None = None) -> str:
        """Count the cause of this cycle's overrun (see the class doc) and the slots it made
        the schedule skip; return the cause. ``collecting``: the garbage collector's pauses
        from the wait for this cycle to its end; ``queued``: the thread's run-queue wait over
        the same span, with the time the hypervisor took its CPU (None where the kernel does
        not say)."""
        cycle, self._cycle = self._cycle, {}
        work = sum(wall for wall, _ in cycle.values())
        late = max(lateness, 0.0)
        if collecting > OFF_CPU * (late + work):
            cause = "gc"
        elif not cycle or lateness > work or (queued is not None
                                               and queued > OFF_CPU * (late + work)):
            cause = "host"
        else:
            stage = max(cycle, key=lambda name: cycle[name][0])
            wall, used = cycle[stage]
            off_cpu = stage not in IO_STAGES and used < OFF_CPU * wall
            explained = queued is None or queued >= OFF_CPU * (wall - used)
            cause = "host" if off_cpu and explained else stage
        self.overruns_by_cause[cause] = self.overruns_by_cause.get(cause, 0) + 1
        self.skipped_by_cause[cause] = self.skipped_by_cause.get(cause, 0) + skipped
        return cause

    def next_cycle(self) -> None:
        self._cycle = {}

    def report(self, last: int | None = None) -> dict[str, dict[str, float]]:
        us = 1e6
        return {name: {"wall_p50_us": self.wall[name].percentile(50, last) * us,
                       "wall_p99_us": self.wall[name].percentile(99, last) * us,
                       "wall_max_us": self.wall[name].max * us,
                       "cpu_p50_us": self.cpu[name].percentile(50, last) * us,
                       "cpu_p99_us": self.cpu[name].percentile(99, last) * us,
                       "cpu_max_us": self.cpu[name].max * us}
                for name in STAGES if self.wall[name].count}
