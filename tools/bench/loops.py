"""The loop ``hil run`` builds against loops of other designs doing the same work a cycle
(``hil bench cycle``'s ``loops``): each with the advantages the runtime has (the thread's timer
slack lowered, the set-up's heap frozen), absolute deadlines with the slots an overrun passed
skipped (all but the naive loop), taking turns in blocks so the host's load falls on each
alike (``measure_loops``).

- ``naive_sleep``: ``time.sleep(period)`` after the work; its lateness is how late it wakes for
  the slot it keeps (a period after its last start), and it drifts;
- ``sleep_until``: absolute deadlines, ``time.sleep(deadline - now)``, no spin;
- ``sleep_then_spin``: absolute deadlines, sleep until ``cycle.spin_us`` before, then spin (the
  runtime's wait with nothing around it);
- ``runtime``: ``hil.loop.runtime.Runtime`` on ``RealClock`` at the profile's ``spin_us``, with a
  device that reads one fixed image and writes nothing and a program whose step is the work,
  no journal, no telemetry: the loop ``hil run`` builds, and what it costs by itself;
- ``runtime_no_spin``: the same at ``spin_us = 0``.

Each: lateness against its own deadline, the thread CPU time a cycle burns (over whole cycles:
the thread's CPU clock read once a cycle in every loop), and the time from each wake-up to the
end of that cycle (``busy``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from hil_tools.bench.measures import percentiles

from hil.app import Choices, Seams, bridge
from hil.config import profile as profile_mod
from hil.config.profile import Profile
from hil.ipan.network import figure9_network
from hil.lfd.view import ProgramView
from hil.loop.clock import RealClock, lower_timer_slack
from hil.loop.gc_pauses import GcPauses
from hil.loop.runtime import Runtime
from hil.station.commands import Command
from hil.station.contract import AXES, BRIDGE_WORDS, INPUT_BITS, OUTPUT_BITS, Phase
from hil.station.image import InputImage, OutputImage, reading

LOOPS = ("naive_sleep", "sleep_until", "sleep_then_spin", "runtime", "runtime_no_spin")

BLOCKS = 4
"""Blocks each loop runs in (2 with ``--quick``), the loops taking turns."""

def work() -> None:
    """Stand-in for the program step: the Figure 9 network stepped once."""
    _NET.step({"x": 0.7, "y": 0.3})

_NET = figure9_network()

@dataclass
class LoopRun:
    """What a loop measured, summed over its blocks."""

    lateness: list[float] = field(default_factory=list)
    cpu_s: float = 0.0
    """Thread CPU time over ``cpu_cycles`` whole cycles."""
    cpu_cycles: int = 0
    drift_s: float = 0.0
    """How much longer the starts were apart than the slots they kept, over ``span_s``: the
    mean period error (``naive_sleep``: every start's; the others: see ``drift``)."""
    span_s: float = 0.0
    skipped: int = 0
    wake_return: list[float] = field(default_factory=list)
    busy: list[float] = field(default_factory=list)
    """From each wake-up to the end of that cycle: the work and all the loop does around it."""
    timer_slack_lowered: bool = True

    def cpu(self, first: float, last: float, cycles: int) -> None:
        self.cpu_s += last - first
        self.cpu_cycles += cycles

    def drift(self, lateness: list[float], slots: list[int], period: float) -> None:
        """On absolute deadlines: how far the wake-ups moved against their slots from the first
        quarter of a block to its last, by the medians of each (one late wake-up does not move
        a schedule of absolute deadlines, so it must not move this figure either)."""
        q = max(1, len(lateness) // 4)
        self.drift_s += float(np.median(lateness[-q:]) - np.median(lateness[:q]))
        self.span_s += float(np.median(slots[-q:]) - np.median(slots[:q])) * period

    def figures(self, period: float) -> dict[str, Any]:
        p = percentiles(self.lateness)
        per_cycle = self.cpu_s / self.cpu_cycles if self.cpu_cycles else math.nan
        f: dict[str, Any] = {
            "lateness_p50_us": p["p50_us"], "lateness_p99_us": p["p99_us"],
            "lateness_max_us": p["max_us"], "cpu_us_per_cycle": per_cycle * 1e6,
            "cpu_share_pct": per_cycle / period * 100, "cycles": len(self.lateness),
            "skipped_slots": self.skipped,
            "period_error_pct": self.drift_s / self.span_s * 100 if self.span_s else None,
            "timer_slack_lowered": self.timer_slack_lowered}
        if self.wake_return:
            f["wake_return_p50_us"] = percentiles(self.wake_return)["p50_us"]
        f["busy_p50_us"] = percentiles(self.busy)["p50_us"]
        return f

def naive_sleep(profile: Profile, cycles: int, into: LoopRun) -> None:
    """``time.sleep(period)`` after the work: a period after the last start, late by the
    sleep's overshoot and the work, every cycle."""
    period = profile.cycle.period_s
    into.timer_slack_lowered &= lower_timer_slack()
    clock, sleep, cpu = time.perf_counter, time.sleep, time.thread_time
    lateness = into.lateness
    with GcPauses():
        cpu_first = cpu_last = cpu()
        first = last = clock()
        for _ in range(cycles):
            cpu_last = cpu()
            sleep(period)
            start = clock()
            lateness.append(start - (last + period))  # woke this late for the slot it kept
            last = start
            work()
            into.busy.append(clock() - start)
    into.cpu(cpu_first, cpu_last, cycles - 1)
    into.drift_s += (last - first) - cycles * period
    into.span_s += cycles * period

def sleep_until(profile: Profile, cycles: int, into: LoopRun) -> None:
    """Absolute deadlines, ``time.sleep(deadline - now)``, no spin; an overrun goes on with
    the next slot still ahead. For ``cycles`` slots, as the runtime's block (a slot skipped
    is not run again)."""
    absolute_deadlines(profile, cycles, into, spin_s=0.0)

def sleep_then_spin(profile: Profile, cycles: int, into: LoopRun) -> None:
    """The least a sleep-then-spin loop does: absolute deadlines, sleep until ``spin_s``
    before, spin the rest; an overrun goes on with the next slot still ahead. For ``cycles``
    slots, as the runtime's block."""
    absolute_deadlines(profile, cycles, into, spin_s=profile.cycle.spin_s)

def absolute_deadlines(profile: Profile, cycles: int, into: LoopRun, spin_s: float) -> None:
    """The loop of both: sleep until ``spin_s`` before each deadline, then (``spin_s`` > 0)
    spin to it, and do the work."""
    period = profile.cycle.period_s
    into.timer_slack_lowered &= lower_timer_slack()
    clock, sleep, cpu = time.perf_counter, time.sleep, time.thread_time
    spins = spin_s > 0
    lateness: list[float] = []
    slots: list[int] = []
    with GcPauses():
        t0 = clock() + period
        slot = 0
        cpu_first = cpu_last = cpu()
        while slot < cycles:
            cpu_last = cpu()
            deadline = t0 + slot * period
            remaining = deadline - clock() - spin_s
            if remaining > 0:
                sleep(remaining)
            woke = clock()
            if spins:
                while woke < deadline:
                    woke = clock()
            lateness.append(woke - deadline)
            slots.append(slot)
            work()
            end = clock()
            into.busy.append(end - woke)
            if end <= deadline + period:
                slot += 1
            else:
                ahead = math.ceil((end - t0) / period)
                into.skipped += min(ahead, cycles) - slot - 1  # the block's slots only
                slot = ahead
    into.cpu(cpu_first, cpu_last, len(lateness) - 1)
    into.lateness += lateness
    into.drift(lateness, slots, period)

class NullDevice:
    """A device that costs nothing: ``read`` returns one fixed image, ``write`` does nothing."""

    def __init__(self) -> None:
        self.image = InputImage(dict.fromkeys(INPUT_BITS, False),
                                {a: reading(0.0, 1.0) for a in AXES},
                                dict.fromkeys(BRIDGE_WORDS, 0))

    def read(self) -> InputImage:
        return self.image

    def write(self, outputs: OutputImage) -> None:
        return None

class NullProgram:
    """A program (``hil.loop.runtime.CycleProgram``) whose step is the bench's work and one fixed
    output image. It reads the thread's CPU clock as its step begins (the one read a cycle
    every loop of the bench makes), keeping the first and the last, and each step's slot."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self.phase = Phase.IDLE
        self.fault: str | None = None
        self.done = False
        self.events: list[tuple[int, str]] = []
        self.trajectory_states: list[tuple[float, float]] = []
        self.outputs = OutputImage(dict.fromkeys(OUTPUT_BITS, False),
                                   dict.fromkeys(BRIDGE_WORDS, 0))
        self.slots: list[int] = []
        """The slot of each step."""
        self.cpu_first = self.cpu_last = 0.0

    def step(self, inputs: InputImage, slot: int, commands: tuple[Command, ...] = ()
             ) -> OutputImage:
        self.cpu_last = time.thread_time()
        if not self.slots:
            self.cpu_first = self.cpu_last
        self.slots.append(slot)
        work()
        return self.outputs

    def snapshot(self) -> dict[str, Any]:
        return {"steps": len(self.slots)}

    def status(self) -> dict[str, Any]:
        return {}

    def view(self) -> ProgramView:
        x, y = _NET.cascades["x"], _NET.cascades["y"]
        slot = self.slots[-1] if self.slots else 0
        return ProgramView(slot, self.phase.name, self.fault, None, None, x, x.inputs, x.outputs,
                           y, y.inputs, y.outputs, (0, 0), 0, "", False, 0, 0)

    def fail(self, reason: str) -> None:
        self.phase, self.fault = Phase.FAULT, reason

def runtime_block(profile: Profile, cycles: int, into: LoopRun, spin_s: float,
                  device: NullDevice | None = None) -> Runtime:
    """The runtime as ``hil run`` builds it (``hil.app``) on the real clock, with the null
    program and device (``device``: another, for tests) for ``cycles`` slots: no journal, no
    telemetry, no progress lines."""
    program = NullProgram(profile)
    clock = RealClock(spin_s)
    null = device or NullDevice()
    in_process = profile_mod.with_overrides(profile, ['station.device="sim-rt"'])
    with bridge(in_process, Choices(telemetry=False),
                Seams(program=program, device=lambda _: null, clock=clock)) as b:
        runtime = b.runtime
        runtime.run((cycles + 0.5) * profile.cycle.period_s)
    into.timer_slack_lowered &= clock.timer_slack_lowered
    lateness = runtime.stats.lateness.values().tolist()
    into.lateness += lateness
    wake_return = runtime.stats.wake_return.values()
    into.wake_return += wake_return.tolist()
    into.busy += (wake_return + runtime.stats.work.values()).tolist()
    into.cpu(program.cpu_first, program.cpu_last, len(program.slots) - 1)
    into.drift(lateness, program.slots, profile.cycle.period_s)
    into.skipped += runtime.schedule.skipped
    return runtime

LoopFunction = Callable[[Profile, int, LoopRun], Any]

LOOP_FUNCTIONS: dict[str, LoopFunction] = {
    "naive_sleep": naive_sleep, "sleep_until": sleep_until, "sleep_then_spin": sleep_then_spin,
    "runtime": lambda p, n, into: runtime_block(p, n, into, p.cycle.spin_s),
    "runtime_no_spin": lambda p, n, into: runtime_block(p, n, into, 0.0),
}

def cycle_profile(period_ms: float, *extra: str) -> Profile:
    """The default profile at ``period_ms``: the cycle watchdog and the PLC's heartbeat watchdog
    at least two cycles long (a profile refuses a shorter PLC watchdog)."""
    watchdog_ms = max(200, 2 * math.ceil(period_ms))
    return profile_mod.load(overrides=[f"cycle.period_ms={period_ms:g}",
                                       f"cycle.max_cycle_ms={max(100.0, period_ms):g}",
                                       f"plc.watchdog_ms={watchdog_ms}", *extra])

def measure_loops(period_ms: float, seconds: float, blocks: int = BLOCKS) -> dict[str, Any]:
    """Every loop for about ``seconds``, in ``blocks`` turns of each (the order rotating)."""
    profile = cycle_profile(period_ms)
    period = profile.cycle.period_s
    cycles = max(2, int(seconds / period / blocks))
    runs = {name: LoopRun() for name in LOOPS}
    for b in range(blocks):
        for name in LOOPS[b % len(LOOPS):] + LOOPS[:b % len(LOOPS)]:
            LOOP_FUNCTIONS[name](profile, cycles, runs[name])
    return {name: run.figures(period) for name, run in runs.items()}
