"""The scan loop: read, step the program, write, journal, publish; real or virtual time.

    device.read() -> program.step(inputs, slot, commands) -> device.write()
        -> sink.record() -> sink.publish()      (queues only: never blocks)

A cycle's own bookkeeping (its figures, the cause of an overrun, the watchdog's verdict, the
steal reading the next cycle starts from) is done in the wait for the next cycle, where the
real clock spins anyway (``RealClock.wait_until``'s ``meanwhile``): it costs no CPU the wait
would not burn, and the cycle from its wake-up to its write carries only the station's work.

Everything the loop reports goes to one ``hil.loop.sink.Sink`` (the journal, telemetry and the
progress lines behind it, put there by the composition root ``hil.app``; the null sink by
default).

The device is anything with ``read()`` and ``write(outputs)`` (see ``hil.station.device``);
hil knows no driver.

A cycle cannot take the run down. Whatever raises in any stage (a driver, the program, the
journal, telemetry), the same cycle writes the safe outputs of the station contract, puts the
program in FAULT with the exception named in an event and in the journal, and the run ends with
``crashed`` set (``hil run`` then exits 1 with one line). A cycle that hangs is reported by a
watchdog on its own thread (``StallWatch``) while it hangs; the PLC's heartbeat watchdog drops
the valves meanwhile. Commands come through a ``hil.loop.inbox.Inbox``: rejected ones become
events, never exceptions.
"""

from __future__ import annotations

import contextlib
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

from hil.config.profile import Profile
from hil.loop.clock import Clock
from hil.loop.inbox import Batch, Inbox
from hil.loop.injection import HostFigures, Injection
from hil.loop.run_queue import Processes, RunQueue, Steal, StealReading
from hil.loop.schedule import Schedule
from hil.loop.sink import Sink, StateView
from hil.loop.stall import StallWatch
from hil.loop.stats import HOST, CycleStats, Samples
from hil.loop.watchdog import Watchdog, WatchdogConfig
from hil.station.commands import Command, Fault, Jog, Resume, Stop
from hil.station.contract import Phase, safe_image
from hil.station.image import InputImage, OutputImage

MAX_REJECTION_EVENTS = 8
"""Rejected commands named one by one per cycle; more are counted in one event."""
LIVE_WINDOW = 3000
"""The once-a-second stats give percentiles over the newest this many cycles (30 s at 10 ms),
computed on the publisher's thread: over a full ring the five percentiles took longer than a
cycle (README, "Figures behind the design"), on the cycle thread an overrun every second."""


class IoDevice(Protocol):
    def read(self) -> InputImage: ...

    def write(self, outputs: OutputImage) -> None: ...


class CycleProgram(Protocol):
    """What the loop needs of a program: any program, the paper's process (``hil.lfd.Program``)
    or another; the loop knows none of them."""

    @property
    def phase(self) -> Phase: ...

    @property
    def fault(self) -> str | None: ...

    @property
    def done(self) -> bool: ...

    @property
    def events(self) -> list[tuple[int, str]]: ...

    def step(self, inputs: InputImage, slot: int, commands: tuple[Command, ...] = ()
             ) -> OutputImage: ...

    def snapshot(self) -> dict[str, Any]:
        """Its state, for the journal (a replay compares it)."""
        ...

    def view(self) -> StateView:
        """This cycle's state for telemetry and the progress line, as references."""
        ...

    def status(self) -> dict[str, Any]:
        """What the once-a-second statistics carry of the program (JSON)."""
        ...

    def fail(self, reason: str) -> None: ...


@dataclass(frozen=True)
class LoopConfig:
    """What the loop takes of a station's profile."""

    period_s: float
    max_consecutive_overruns: int
    max_cycle_s: float
    """One cycle longer than this not owed to the host faults (and a stall is reported)."""
    state_every_s: float
    """A state sample this often (the telemetry's rate)."""
    plc_watchdog_s: float
    """The PLC drops the valves after this long without a write."""

    @classmethod
    def of(cls, profile: Profile) -> LoopConfig:
        return cls(profile.cycle.period_s, profile.cycle.overrun_limit,
                   profile.cycle.max_cycle_s, 1.0 / profile.telemetry.rate_hz,
                   profile.plc.watchdog_s)


class Ended(NamedTuple):
    """A cycle that has ended, as its housekeeping (in the wait for the next) needs it."""

    slot: int
    lateness: float
    """From the deadline to the wake-up."""
    wake_return: float
    """From the wake-up to the cycle's first line."""
    start_late: float
    """From the deadline to the cycle's first line."""
    cycle_s: float
    io_s: float
    skipped: int
    overran: bool
    collecting: float
    """The garbage collector's pauses from the wait for it to its end."""
    stolen: float | None
    """The steal of the thread's CPU over its work, read after an overrun."""
    stalled_s: float | None
    """The time without a write it ended, where that passed the PLC's watchdog."""


STATUS_EVERY_S = 0.2
"""How often (in slot time) the progress line is given a new view."""


MAX_SLOTS_APART = 2 ** 62


def slots_apart(every_s: float, period_s: float) -> int:
    """How many slots apart something done every ``every_s`` falls: at least 1, and at most a
    count that never comes (a rate so low its interval does not fit a float: 5e-324 Hz)."""
    return max(1, round(min(every_s / period_s, MAX_SLOTS_APART)))


class Runtime:
    def __init__(self, program: CycleProgram, device: IoDevice, clock: Clock,
                 config: LoopConfig, *,
                 sink: Sink | None = None, inbox: Inbox | None = None,
                 injection: Injection | None = None, station_pids: Sequence[int] = (),
                 host_figures: HostFigures | None = None) -> None:
        """``sink``: where it reports (the null sink: nowhere); ``host_figures``: where the
        host's figures are read (a test's files in place of the kernel's); ``station_pids``: the
        station's processes on this host, started by the run (an emulator, a hub): in a device
        outage, the time they waited for the CPU is told the program as the host's
        (``InputImage.host_s``)."""
        self.config = config
        self.program = program
        self.device = device
        self.clock = clock
        self.sink = sink or Sink()
        self.inbox = inbox
        self.injection = injection
        self.host_figures = host_figures or HostFigures()
        self.period = config.period_s
        self.watchdog = Watchdog(WatchdogConfig(config.max_consecutive_overruns,
                                                config.max_cycle_s))
        self.stats = CycleStats()
        self.schedule = Schedule(self.period, 0.0)
        self.state_every = slots_apart(config.state_every_s, self.period)
        self.stats_every = slots_apart(1.0, self.period)
        self.status_every = slots_apart(STATUS_EVERY_S, self.period)
        self.publish_cost = Samples()
        """Seconds the cycle spent handing a state sample to the sink."""
        self.stop_reason: str | None = None
        self.pending: list[Command] = []
        """Commands of the runtime itself (a stop, a watchdog fault) for the next cycle."""
        self.last_outputs: OutputImage | None = None
        self.crashed: str | None = None
        """Why the run ended inside a cycle: the exception and the stage it came from."""
        self.crash_traceback: str | None = None
        self.rejected = 0
        self.commands_dropped = 0
        self.stage = "idle"
        self.cycle_started: float | None = None
        """``time.monotonic()`` when the current cycle began; None between cycles."""
        self._events_seen = 0
        self._last_jog: tuple[str, str] | None = None
        """The last jog named in an event and who sent it (its repeats are not named)."""
        self._stop_sent = False
        self.status: dict[str, Any] = {}
        self.phase_now: tuple[str, str | None] = (program.phase.name, program.fault)
        """The phase and fault after the last step, as one tuple (read by other threads)."""
        self.run_queue: RunQueue | None = None
        """The cycle thread's scheduler statistics (opened by ``run`` on that thread), read at
        every stage's start: an overrun's host share (``hil.loop.stats.StageTimes``)."""
        self.steal: Steal | None = None
        """The time the hypervisor took the cycle thread's CPU (opened by ``run``), read when
        a cycle starts and, after an overrun, when it ends."""
        self._steal_at_start: StealReading | None = None
        self._ended: Ended | None = None
        """The last cycle, until its figures are closed in the wait for the next."""
        self.plc_watchdog_s = config.plc_watchdog_s
        self._written_at: float | None = None
        self.station_processes = Processes(station_pids) if station_pids else None
        self._in_outage = False
        self._outage_held_s = 0.0
        """Of the current device outage, the slots the host held this bridge's own cycle
        (overruns of cause ``host``), in seconds: slots the device was not asked in."""

    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask the loop to end after writing safe outputs (from a signal handler)."""
        self.stop_reason = reason

    @property
    def stop_requested(self) -> bool:
        return self.stop_reason is not None

    def run(self, max_seconds: float, stall_after_s: float | None = None) -> dict[str, float]:
        """Cycle until the program is done, the time is up or a cycle crashed.

        ``stall_after_s``: report a cycle that has not finished after this long (real time
        only; default ``max_cycle_s``)."""
        clock = self.clock
        with self.stats.gc:  # the set-up's heap frozen out of the collector's way, before
            # the first deadline is set: the collection that precedes the freeze takes ms
            self.schedule = Schedule(self.period, clock.now() + self.period)
            limit_slots = int(max_seconds / self.period)
            watch = None
            if clock.real:
                watch = StallWatch(self, stall_after_s or self.config.max_cycle_s)
                self.run_queue = RunQueue(self.host_figures.schedstat)
                self.stats.stages.probe = self.run_queue.raw
                self.steal = Steal(self.host_figures.stat)
                self._steal_at_start = self.steal.read()
            try:
                while (not self.program.done and self.crashed is None
                       and self.schedule.slot < limit_slots):
                    if self.stop_reason is not None and not self._stop_sent:
                        self.pending.append(Stop())
                        self._stop_sent = True
                    self._cycle()
            finally:
                self._close(self._ended)
                self._ended = None
                if watch is not None:
                    watch.close()
                if self.run_queue is not None:
                    self.run_queue.close()
                if self.steal is not None:
                    self.steal.close()
        if self.last_outputs is not None and self.crashed is None:
            self.device.write(safe_image(self.last_outputs))
        self.sink.publish("stats", dict(self._status()))
        return self.stats.report(self.schedule)

    def _stage(self, name: str, slot: int) -> None:
        self.stage = name
        self.stats.stages.enter(name)
        if self.injection is not None:
            self.injection.at(name, slot * self.period, self.program.phase.name)

    def _cycle(self) -> None:
        clock, schedule, stats = self.clock, self.schedule, self.stats
        deadline = schedule.deadline()
        collected = stats.gc.total_s  # before the wait: a pause there makes the cycle late
        woke = clock.wait_until(deadline, self._housekeeping)
        start = clock.now()
        self.cycle_started = time.monotonic()
        slot = schedule.slot
        inputs: InputImage | None = None
        batch = Batch([], [], 0)
        stalled_s: float | None = None
        io_s = 0.0
        try:
            self._stage("read", slot)
            inputs = self._held_by_host(self.device.read())
            t_read = clock.now()
            batch = self._take_commands(slot)
            if any(isinstance(c, Resume) for c in batch.commands):
                self.watchdog.rearm()
            self._stage("step", slot)
            outputs = self.program.step(inputs, slot, tuple(batch.commands))
            self.phase_now = (self.program.phase.name, self.program.fault)
            self._stage("write", slot)
            t_write = clock.now()
            self.device.write(outputs)
            t_written = clock.now()
            stalled_s = self._past_plc_watchdog(t_written)
            self.last_outputs = outputs
            io_s = (t_read - start) + (t_written - t_write)
            self._stage("journal", slot)
            if self.sink.journaling:
                record = {"slot": slot, "t": start, "in": inputs.to_json(),
                          "cmd": [c.text for c in batch.commands], "out": outputs.to_json(),
                          "state": self.program.snapshot()}
                if batch.commands:
                    record["by"] = batch.senders
                if batch.rejected:
                    record["rejected"] = [r.why for r in batch.rejected]
                    record["rejected_by"] = [r.sender for r in batch.rejected]
                if stalled_s is not None:
                    record["unwritten_ms"] = round(stalled_s * 1000, 1)
                self.sink.record(record)
            self._stage("publish", slot)
            self._report(slot, inputs, outputs)
        except Exception as exc:
            self._crash(slot, start, exc, inputs, batch)
        finally:
            self.stage = "idle"
            self.cycle_started = None
        stats.stages.enter("hand-off")
        self.sink.flush()
        stats.stages.end_cycle()
        end = clock.now()
        overruns = schedule.overruns
        skipped = schedule.finish(end)
        overran = schedule.overruns > overruns
        self._ended = Ended(slot, woke - deadline, start - woke, start - deadline, end - start,
                            io_s, skipped, overran, stats.gc.total_s - collected,
                            self._stolen() if overran else None, stalled_s)

    def _housekeeping(self) -> None:
        """In the wait for the next cycle: the last one's figures, the cause of its overrun,
        the watchdog, and the steal reading the next one starts from."""
        self._close(self._ended)
        self._ended = None
        if self.steal is not None:
            self._steal_at_start = self.steal.read()

    def _close(self, e: Ended | None) -> None:
        """A cycle's figures and verdicts, once it has ended (``_housekeeping``, or the run's
        end for its last cycle)."""
        if e is None:
            return
        stats = self.stats
        stats.lateness.add(e.lateness)
        stats.wake_return.add(e.wake_return)
        stats.io.add(e.io_s)
        stats.work.add(e.cycle_s)
        stats.cycles += 1
        stats.stages.settle()
        cause = None
        if e.overran:
            cause = stats.stages.overrun(e.start_late, e.skipped, e.collecting, e.stolen)
            if cause == HOST and self._in_outage:  # slots not asked, no more than the host's
                self._outage_held_s += min(e.skipped * self.period, stats.stages.last_host_s)
        reason = self.watchdog.check(e.cycle_s, cause)
        if reason is not None:
            self.pending.append(Fault(reason))
        if e.stalled_s is not None:
            self.event(e.slot, f"{e.stalled_s * 1000:.0f} ms without a write, past the PLC's "
                               f"watchdog of {self.plc_watchdog_s * 1000:g} ms (cause "
                               f"{cause or 'none'}): it has dropped the valves, the magnet "
                               "kept; the process goes on from where the axes stopped")

    def _held_by_host(self, inputs: InputImage) -> InputImage:
        """The image with the host's share of the current device outage (``host_s``), on its
        failed reads and the good read that ends it; only an outage looks (nothing on the
        usual cycle)."""
        if inputs.ok and not self._in_outage:
            return inputs
        if not self._in_outage:
            self._in_outage, self._outage_held_s = True, 0.0
            if self.station_processes is not None:
                self.station_processes.start()
            return inputs
        self._in_outage = not inputs.ok
        host_s = self._outage_host_s()
        return inputs._replace(host_s=host_s) if host_s else inputs

    def _outage_host_s(self) -> float:
        """The outage's time that was the host's: what the station's processes on this host
        waited for the CPU, or the slots the host held this bridge's cycle, whichever is more
        (both may be the same stall of the host: never their sum)."""
        waited = 0.0 if self.station_processes is None else self.station_processes.waited_s()
        return max(waited, self._outage_held_s)

    def _stolen(self) -> float | None:
        """The hypervisor's steal of the cycle thread's CPU over this cycle's work (None where
        it cannot be told; 0 in virtual time, where nothing is the host's)."""
        if self.steal is None:
            return 0.0
        return Steal.between(self._steal_at_start, self.steal.read())

    def _past_plc_watchdog(self, written_at: float) -> float | None:
        """The time since the last write where it passed the PLC's watchdog (its heartbeat
        stopped that long: the PLC has dropped the valves), else None."""
        last, self._written_at = self._written_at, written_at
        if last is None or written_at - last <= self.plc_watchdog_s:
            return None
        return written_at - last

    def _take_commands(self, slot: int) -> Batch:
        batch = self.inbox.take() if self.inbox is not None else Batch([], [], 0)
        if batch.commands:  # the hot path builds nothing on the usual cycle without commands
            named = 0
            for command, sender in zip(batch.commands, batch.senders, strict=True):
                if isinstance(command, Jog):  # repeated while held: named when it changes
                    if (command.text, sender) == self._last_jog:
                        continue
                    self._last_jog = (command.text, sender)
                if named < MAX_REJECTION_EVENTS:
                    named += 1
                    self.event(slot, f"command from {sender}: {command.text}")
        if self.pending:
            batch.commands[:0] = self.pending
            batch.senders[:0] = ["the runtime"] * len(self.pending)
            self.pending = []
        self.rejected += len(batch.rejected)
        for r in batch.rejected[:MAX_REJECTION_EVENTS]:
            self.event(slot, f"command rejected: {r.why}" + (f" (from {r.sender})" if r.sender
                                                              else ""))
        if len(batch.rejected) > MAX_REJECTION_EVENTS:
            self.event(slot, f"and {len(batch.rejected) - MAX_REJECTION_EVENTS} more commands "
                             f"rejected in this cycle")
        if batch.dropped:
            self.commands_dropped += batch.dropped
            self.event(slot, f"{batch.dropped} commands dropped: more were waiting than the "
                             f"inbox holds")
        return batch

    def event(self, slot: int, text: str) -> None:
        """An event of the runtime's own (the program's are reported from its event list)."""
        self.sink.line(f"[{slot * self.period:8.2f} s] {text}")
        self.sink.publish("event", {"slot": slot, "text": text})

    def _crash(self, slot: int, started: float, exc: Exception, inputs: InputImage | None,
               batch: Batch) -> None:
        """The same cycle: safe outputs, FAULT, the reason in the journal and the events."""
        stage = self.stage
        reason = f"{type(exc).__name__} in the {stage} stage at slot {slot}: {exc}"
        self.crashed = reason
        self.crash_traceback = traceback.format_exc()
        outputs = safe_image(self.last_outputs)
        try:
            self.device.write(outputs)
            self.last_outputs = outputs
        except Exception as write_exc:
            self.crashed += f"; the safe outputs could not be written: {write_exc}"
        try:
            self.program.fail(f"internal error: {reason}")
        except Exception:  # a broken program: the runtime's own event still says why
            self.event(slot, f"phase FAULT: internal error: {reason}")
        if self.sink.journaling and stage != "journal":
            with contextlib.suppress(Exception):
                self.sink.record({
                    "slot": slot, "t": started, "crash": reason,
                    "in": None if inputs is None else inputs.to_json(),
                    "cmd": [c.text for c in batch.commands], "out": outputs.to_json()})
        with contextlib.suppress(Exception):
            self._report_events()
            status = self._status(LIVE_WINDOW)  # now: the status queryable says it crashed
            self.sink.publish("stats", dict(status))

    def _report_events(self) -> None:
        events = self.program.events
        while self._events_seen < len(events):
            at, text = events[self._events_seen]
            self._events_seen += 1
            self.sink.line(f"[{at * self.period:8.2f} s] {text}")
            self.sink.publish("event", {"slot": at, "text": text})

    def _report(self, slot: int, inputs: InputImage, outputs: OutputImage) -> None:
        program = self.program
        self._report_events()
        sink = self.sink
        if slot % self.state_every == 0 and sink.publishing:
            t0 = time.perf_counter()
            sink.publish("state", (program.view(), inputs, outputs.bits), self._encode_state)
            self.publish_cost.add(time.perf_counter() - t0)
        if slot % self.stats_every == 0:
            # the report is built on the publisher's thread, not the cycle's
            sink.publish("stats", LIVE_WINDOW, self._live_status)
        if slot % self.status_every == 0 and sink.viewing:
            sink.view(program.view())

    def _encode_state(self, sample: tuple[StateView, InputImage, dict[str, bool]]
                      ) -> dict[str, Any]:
        """Runs on the publisher thread."""
        view, inputs, bits = sample
        return view.to_json(self.period, inputs, bits)

    def current_status(self) -> dict[str, Any]:
        """What the status queryable answers (on Zenoh's thread): the statistics of the last
        report (once a second), with the phase and the fault of the last step (taken together
        by the cycle, so they belong to one another)."""
        phase, fault = self.phase_now
        return {**self.status, "phase": phase, "fault": fault}

    def _live_status(self, last: int) -> dict[str, Any]:
        return dict(self._status(last))

    def _status(self, last: int | None = None) -> dict[str, Any]:
        """The statistics and where the process is (published once a second; the status
        queryable answers it with the phase of now, ``current_status``)."""
        report: dict[str, Any] = dict(self.stats.report(self.schedule, last))
        report.update(self.sink.figures())
        report["commands_rejected"] = self.rejected
        report["commands_dropped"] = self.commands_dropped
        report["phase"] = self.program.phase.name
        report["fault"] = self.program.fault
        report.update(self.program.status())
        if self.crashed is not None:
            report["crashed"] = self.crashed
        self.status = report
        return report
