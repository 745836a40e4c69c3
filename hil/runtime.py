"""The scan loop: read, step the program, write, journal, publish; real or virtual time.

    devices.read() -> program.step(inputs, slot, commands) -> devices.write()
        -> journal.append() -> telemetry.publish()      (queue only: never blocks)

The device is anything with ``read()`` and ``write(outputs)`` (see ``devices.base``); hil knows
no driver.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

from hil.cycle import Clock, CycleStats, Samples, Schedule, Watchdog, WatchdogConfig
from hil.image import InputImage, OutputImage
from hil.journal import Journal
from hil.lfd import Program
from hil.net import contradictions
from hil.telemetry import Telemetry


class IoDevice(Protocol):
    def read(self) -> InputImage: ...

    def write(self, outputs: OutputImage) -> None: ...


def safe(outputs: OutputImage) -> OutputImage:
    """Valves to centre, Z up; the magnet and the data words as they are."""
    bits = dict(outputs.bits)
    for name in ("x_extend", "x_retract", "y_extend", "y_retract", "z_down"):
        bits[name] = False
    return OutputImage(bits, outputs.data)


class Runtime:
    def __init__(self, program: Program, device: IoDevice, clock: Clock, *,
                 journal: Journal | None = None, telemetry: Telemetry | None = None,
                 progress: Callable[[str], None] | None = None) -> None:
        profile = program.profile
        self.program = program
        self.device = device
        self.clock = clock
        self.journal = journal
        self.telemetry = telemetry
        self.progress = progress
        self.period = profile.cycle.period_s
        self.watchdog = Watchdog(WatchdogConfig(profile.cycle.max_consecutive_overruns,
                                                profile.cycle.max_cycle_s))
        self.stats = CycleStats()
        self.schedule = Schedule(self.period, 0.0)
        rate = profile.telemetry.rate_hz
        self.state_every = max(1, round(1.0 / (rate * self.period)))
        self.stats_every = max(1, round(1.0 / self.period))
        self.publish_cost = Samples()
        """Seconds the cycle spent handing a state sample to telemetry."""
        self.stop_requested = False
        self.pending: list[str] = []
        self.last_outputs: OutputImage | None = None
        self._events_seen = 0
        self.status: dict[str, Any] = {}

    def request_stop(self) -> None:
        """Ask the loop to end after writing safe outputs (from a signal handler)."""
        self.stop_requested = True

    def run(self, max_seconds: float) -> dict[str, float]:
        clock = self.clock
        self.schedule = Schedule(self.period, clock.now() + self.period)
        limit_slots = int(max_seconds / self.period)
        program = self.program
        while not program.done and self.schedule.slot < limit_slots:
            if self.stop_requested:
                self.pending.append("stop")
            self._cycle()
        if self.last_outputs is not None:
            self.device.write(safe(self.last_outputs))
        self._publish_stats()
        return self.stats.report(self.schedule)

    def _cycle(self) -> None:
        clock, schedule, stats = self.clock, self.schedule, self.stats
        deadline = schedule.deadline()
        clock.wait_until(deadline)
        start = clock.now()
        stats.lateness.add(start - deadline)
        inputs = self.device.read()
        t_read = clock.now()
        commands = tuple(self.pending)
        self.pending.clear()
        if self.telemetry is not None:
            commands += self.telemetry.commands()
        if "resume" in commands:
            self.watchdog.rearm()
        slot = schedule.slot
        outputs = self.program.step(inputs, slot, commands)
        if self.watchdog.tripped is not None:
            outputs = safe(outputs)
        t_write = clock.now()
        self.device.write(outputs)
        t_written = clock.now()
        self.last_outputs = outputs
        stats.io.add((t_read - start) + (t_written - t_write))
        if self.journal is not None:
            self.journal.append(slot, start, inputs, commands, outputs, self.program.snapshot())
        self._report(slot, inputs, outputs)
        if self.telemetry is not None:
            self.telemetry.flush()
        end = clock.now()
        stats.work.add(end - start)
        stats.cycles += 1
        schedule.finish(end)
        reason = self.watchdog.check(schedule, end - start)
        if reason is not None:
            self.pending.append(f"fault {reason}")

    def _report(self, slot: int, inputs: InputImage, outputs: OutputImage) -> None:
        program = self.program
        events = program.events
        while self._events_seen < len(events):
            at, text = events[self._events_seen]
            self._events_seen += 1
            if self.progress is not None:
                self.progress(f"[{at * self.period:8.2f} s] {text}")
            if self.telemetry is not None:
                self.telemetry.publish("event", {"slot": at, "text": text})
        if slot % self.state_every == 0 and self.telemetry is not None:
            t0 = time.perf_counter()
            cx, cy = program.cascades["x"], program.cascades["y"]
            self.telemetry.publish("state", (
                slot, program.phase.name, program.fault, inputs.ok, program.positions["x"],
                program.positions["y"], outputs.bits, cx.inputs, cx.outputs, cy.inputs,
                cy.outputs), self._encode_state)
            self.publish_cost.add(time.perf_counter() - t0)
        if slot % self.stats_every == 0:
            self._publish_stats()

    def _encode_state(self, sample: tuple[Any, ...]) -> dict[str, Any]:
        """Runs on the publisher thread: the state sample as JSON types."""
        slot, phase, fault, ok, px, py, bits, ux, sx, uy, sy = sample
        cascades = self.program.cascades
        return {
            "slot": slot,
            "t_s": slot * self.period,
            "phase": phase,
            "fault": fault,
            "device_ok": ok,
            "position_mm": {a: (None if p is None or not p.usable else p.mm)
                            for a, p in (("x", px), ("y", py))},
            "outputs": bits,
            "mu_e": {"x": sx, "y": sy},
            "mu_ctr": {"x": contradictions(cascades["x"].coefficients, ux, sx),
                       "y": contradictions(cascades["y"].coefficients, uy, sy)},
        }

    def _publish_stats(self) -> None:
        report: dict[str, Any] = dict(self.stats.report(self.schedule))
        if self.telemetry is not None:
            report["telemetry_dropped"] = self.telemetry.dropped
            report["telemetry_published"] = self.telemetry.published
        report["phase"] = self.program.phase.name
        report["fault"] = self.program.fault
        self.status = report
        if self.telemetry is not None:
            self.telemetry.publish("stats", dict(report))

