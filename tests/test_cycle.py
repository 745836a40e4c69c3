"""The cycle: slot bookkeeping, the missed-slot policy, the watchdog, virtual time."""

import time

import pytest

from hil.config import profile
from hil.lfd import Program
from hil.loop.clock import RealClock, VirtualClock
from hil.loop.runtime import LoopConfig, Runtime
from hil.loop.schedule import Schedule
from hil.loop.stats import Samples
from hil.loop.watchdog import Watchdog, WatchdogConfig
from hil.station.contract import BRIDGE_WORDS, INPUT_BITS
from hil.station.image import InputImage, OutputImage, reading


def test_schedule_on_time():
    s = Schedule(0.01, 100.0)
    assert s.deadline() == 100.0
    assert s.finish(100.004) == 0
    assert s.slot == 1 and s.deadline() == pytest.approx(100.01)


def test_schedule_skips_to_the_next_future_slot_and_counts():
    s = Schedule(0.01, 0.0)
    # slot 0 runs until 0.035: slots 1, 2 and 3 began meanwhile; 1 and 2 are gone, 3 is late
    # too (it began at 0.03), so the next slot still ahead is 4: three skipped
    assert s.finish(0.035) == 3
    assert (s.slot, s.skipped, s.overruns, s.consecutive_overruns) == (4, 3, 1, 1)
    assert s.finish(0.041) == 0  # slot 4 on time again
    assert s.consecutive_overruns == 0
    # ending exactly at the next start is not an overrun
    assert s.finish(0.06) == 0


def test_watchdog_trips_on_the_bridges_own_overruns_in_a_row():
    w = Watchdog(WatchdogConfig(max_consecutive_overruns=3, max_cycle_s=0.05))
    assert w.check(0.015, "step") is None
    assert w.check(0.015, "journal") is None
    # the host's and the device's overruns neither count nor break the row
    for cause in ("host", "read", "write", "host"):
        assert w.check(0.015, cause) is None
    assert w.check(0.015, "gc") == ("cycle watchdog: 3 overruns in a row owed to the bridge's "
                                    "own work (1 gc, 1 journal, 1 step)")
    assert w.check(0.015, "step") is None  # reported once
    w.rearm()
    # a cycle on time ends the row
    assert w.check(0.015, "step") is None and w.check(0.015, "step") is None
    assert w.check(0.005, None) is None
    assert w.check(0.015, "step") is None and w.check(0.015, "step") is None


def test_watchdog_never_trips_on_a_busy_host_or_a_slow_device():
    w = Watchdog(WatchdogConfig(max_consecutive_overruns=3, max_cycle_s=0.05))
    for _ in range(1000):
        for cause in ("host", "read", "write"):
            assert w.check(0.015, cause) is None
    assert w.check(0.5, "host") is None  # a host stall of 500 ms: counted, not a fault


@pytest.mark.parametrize("cause", ["step", "read", "write", "journal", "gc"])
def test_watchdog_trips_on_one_long_cycle_the_host_did_not_cause(cause):
    w = Watchdog(WatchdogConfig(max_consecutive_overruns=3, max_cycle_s=0.05))
    assert w.check(0.05, cause) is None  # at the limit
    assert w.check(0.06, cause) == (f"cycle watchdog: one cycle took 60.0 ms (limit 50 ms; "
                                    f"cause {cause})")


def test_samples_ring():
    s = Samples(capacity=4)
    for v in (5.0, 1.0, 2.0, 3.0, 4.0):
        s.add(v)
    assert sorted(s.values().tolist()) == [1.0, 2.0, 3.0, 4.0]  # the oldest (5) fell out
    assert s.max == 5.0 and s.count == 5
    assert s.percentile(50) == 2.5


def test_virtual_clock_advances_the_world():
    steps = []
    c = VirtualClock(steps.append)
    c.wait_until(0.01)
    c.wait_until(0.01)
    c.wait_until(0.03)
    assert steps == pytest.approx([0.01, 0.02]) and c.now() == pytest.approx(0.03)


def test_real_clock_is_never_early():
    c = RealClock(spin_s=200e-6)
    for _ in range(20):
        deadline = c.now() + 0.002
        c.wait_until(deadline)
        assert c.now() >= deadline


class SlowDevice:
    """A device whose reads take ``delays[n]`` seconds, virtual and real (waiting, as for a
    reply: off the CPU)."""

    def __init__(self, clock, delays, image):
        self.clock, self.delays, self.image = clock, delays, image
        self.written = []
        self.reads = 0

    def read(self):
        delay = self.delays.get(self.reads, 0.0)
        self.clock.t += delay
        time.sleep(delay)
        self.reads += 1
        return self.image

    def write(self, outputs: OutputImage):
        self.written.append(outputs)


def station_image():
    bits = dict.fromkeys(INPUT_BITS, False)
    bits.update(x_at_min=True, y_at_min=True, z_up=True, air_ok=True)
    data = dict.fromkeys(BRIDGE_WORDS, 0)
    return InputImage(bits, {"x": reading(0.0, 700.0), "y": reading(0.0, 500.0)}, data)


class SlowProgram(Program):
    """The program whose step of cycle ``n`` takes ``delays[n]`` seconds of its own work: the
    virtual clock moves on by that much while the thread computes for as long."""

    def __init__(self, profile, clock, delays):
        super().__init__(profile)
        self.clock, self.delays, self.steps = clock, delays, 0

    def step(self, inputs, slot, commands=()):
        delay = self.delays.get(self.steps, 0.0)
        self.steps += 1
        if delay:
            self.clock.t += delay
            burnt = time.thread_time() + delay
            while time.thread_time() < burnt:  # bounded: the thread's own CPU time
                pass
        return super().step(inputs, slot, commands)


def test_runtime_skips_counts_and_trips_the_watchdog_on_its_own_work_in_virtual_time():
    p = profile.load(overrides=["cycle.max_consecutive_overruns=3"])
    clock = VirtualClock()
    # cycle 5's step takes 25 ms (skips 2 slots); cycles 10-12 each take 15 ms (3 in a row)
    program = SlowProgram(p, clock, {5: 0.025, 10: 0.015, 11: 0.015, 12: 0.015})
    device = SlowDevice(clock, {}, station_image())
    rt = Runtime(program, device, clock, LoopConfig.of(p))
    stats = rt.run(max_seconds=0.3)
    assert stats["skipped_slots"] == 2 + 3
    assert stats["overruns"] == 4
    # the step's own work on the CPU (in virtual time nothing is the host's)
    assert stats["overruns_by_cause"] == {"step": 4}
    assert stats["skipped_by_cause"] == {"step": 5}
    # FAULT, then HOLD (the condition is gone) until an operator resumes
    assert program.phase.name == "HOLD"
    fault = "cycle watchdog: 3 overruns in a row owed to the bridge's own work (3 step)"
    assert program.fault == fault
    assert any(t == f"phase FAULT: fault: {fault}" for _, t in program.events)
    # from the tripping cycle on, every valve output is off
    valves = ("x_extend", "x_retract", "y_extend", "y_retract", "z_down")
    assert all(not any(o.bits[v] for v in valves) for o in device.written[13:])


def test_a_slow_device_is_counted_and_never_trips_the_watchdog_in_virtual_time():
    p = profile.load(overrides=["cycle.max_consecutive_overruns=3"])
    clock = VirtualClock()
    # every read of cycles 10-40 takes 15 ms: 31 overruns in a row, all waiting for the device
    device = SlowDevice(clock, {n: 0.015 for n in range(10, 41)}, station_image())
    program = Program(p)
    stats = Runtime(program, device, clock, LoopConfig.of(p)).run(max_seconds=1.0)
    assert stats["overruns"] == 31 and stats["overruns_by_cause"] == {"read": 31}
    assert program.fault is None and program.phase.name not in ("FAULT", "HOLD")


class FakeTimes:
    """perf_counter and thread_time under the test's control."""

    def __init__(self):
        self.wall = 1000.0
        self.cpu = 100.0  # a thread that has run a while: a difference taken as a sum shows

    def perf_counter(self):
        return self.wall

    def thread_time(self):
        return self.cpu

    def spend(self, wall, cpu):
        self.wall += wall
        self.cpu += cpu


MS = 0.001
NO = None
"""No scheduler statistics: the kernel does not say."""
LEFT, KEPT = False, True
"""The stage's thread left its CPU (blocked or switched out), or never did."""


@pytest.mark.parametrize(
    ("stage", "wall", "cpu", "queued", "kept", "late", "late_queued", "collecting", "stolen",
     "cause"), [
        # without the kernel's figures nothing is the host's
        ("step", 12 * MS, 11 * MS, NO, LEFT, 0, NO, 0, NO, "step"),   # the bridge's own work
        ("journal", 12 * MS, 11 * MS, NO, LEFT, 0, NO, 8 * MS, NO, "gc"),  # the collector
        ("journal", 12 * MS, 11 * MS, NO, LEFT, 0, NO, 2 * MS, NO, "journal"),  # too short
        ("read", 12 * MS, 0.1 * MS, NO, LEFT, 0, NO, 9 * MS, NO, "gc"),
        ("step", 2 * MS, 2 * MS, NO, LEFT, 11 * MS, NO, 11 * MS, NO, "gc"),  # paused the wait
        ("step", 12 * MS, 1 * MS, NO, LEFT, 0, NO, 0, NO, "step"),  # off the CPU: unknown why
        ("journal", 12 * MS, 0.5 * MS, NO, LEFT, 0, NO, 0, NO, "journal"),
        ("read", 12 * MS, 0.1 * MS, NO, LEFT, 0, NO, 0, NO, "read"),   # waiting for the device
        ("write", 12 * MS, 0.1 * MS, NO, LEFT, 0, NO, 0, NO, "write"),
        ("step", 2 * MS, 2 * MS, NO, LEFT, 11 * MS, NO, 0, NO, "wake"),  # woke late: unknown why
        # the run-queue wait (hil.loop.run_queue) in the stage's own window
        ("read", 12 * MS, 0.1 * MS, 9 * MS, LEFT, 0, 0, 0, 0, "host"),  # the reply, not the CPU
        ("read", 12 * MS, 0.1 * MS, 2 * MS, LEFT, 0, 0, 0, 0, "read"),  # mostly the device
        ("step", 12 * MS, 1 * MS, 10 * MS, LEFT, 0, 0, 0, 0, "host"),   # runnable, not running
        ("step", 12 * MS, 1 * MS, 0, LEFT, 0, 0, 0, 0, "step"),     # off the CPU, never queued
        ("journal", 12 * MS, 11 * MS, 0, LEFT, 0, 0, 0, 0, "journal"),
        # a late wake-up is the host's only where the thread waited on the run queue
        ("step", 2 * MS, 2 * MS, 0, KEPT, 11 * MS, 10 * MS, 0, 0, "host"),
        ("step", 2 * MS, 2 * MS, 0, KEPT, 11 * MS, 2 * MS, 0, 0, "wake"),
        ("step", 2 * MS, 2 * MS, 0, KEPT, 11 * MS, 0, 0, 20 * MS, "wake"),  # steal: no excuse
        # the wait of the wake-up is the one before the first stage, not the first stage's too
        ("read", 12 * MS, 0.1 * MS, 10 * MS, LEFT, 11 * MS, 0, 0, 0, "read"),
        # the hypervisor's steal of the CPU, only while the thread never left it
        ("step", 12 * MS, 1 * MS, 0, KEPT, 0, 0, 0, 11 * MS, "host"),   # stolen while it ran
        ("write", 125 * MS, 20 * MS, 0, KEPT, 0, 0, 0, 100 * MS, "host"),  # in a request too
        ("step", 12 * MS, 1 * MS, 0, KEPT, 0, 0, 0, 2 * MS, "step"),    # too little steal
        ("step", 12 * MS, 1 * MS, 0, KEPT, 0, 0, 0, NO, "step"),        # the CPU changed
        ("step", 12 * MS, 1 * MS, 0, LEFT, 0, 0, 0, 11 * MS, "step"),   # it slept meanwhile
        ("read", 400 * MS, 0.1 * MS, 0, LEFT, 0, 0, 0, 450 * MS, "read"),  # a hang, steal or not
        # steal beyond the stage's window (a figure that grows faster than time) is capped at
        # the time the thread was not seen running: 150 ms of a stage that ran 250 of 400 ms
        ("step", 400 * MS, 250 * MS, 0, KEPT, 0, 0, 0, 10_000 * MS, "step"),
    ])
def test_an_overrun_is_owed_to_its_stage_or_to_the_host(monkeypatch, stage, wall, cpu, queued,
                                                        kept, late, late_queued, collecting,
                                                        stolen, cause):
    import hil.loop.stats as cycle_mod

    fake = FakeTimes()
    monkeypatch.setattr(cycle_mod, "time", fake)
    sched = {"waited": 0, "slices": 0}

    def probe():  # /proc/thread-self/schedstat: on the CPU, waiting, timeslices (ns, ns, n)
        if queued is None:
            return None
        return f"{round(fake.cpu * 1e9)} {sched['waited']} {sched['slices']}\n".encode()

    times = cycle_mod.StageTimes(probe)
    times.end_cycle()  # the previous cycle's end: the wait for this one starts here
    times.settle()
    if late_queued:
        sched["waited"] += round(late_queued * 1e9)
        sched["slices"] += 1
    for name in cycle_mod.STAGES:
        times.enter(name)
        if name == stage:
            fake.spend(wall, cpu)
            sched["waited"] += round((queued or 0) * 1e9)
            sched["slices"] += 0 if kept else 1
        else:
            fake.spend(0.0001, 0.0001)
    times.end_cycle()
    times.settle()
    assert times.overrun(late, skipped=3, collecting=collecting, stolen=stolen) == cause
    assert times.overruns_by_cause == {cause: 1}
    assert times.skipped_by_cause == {cause: 3}
    report = times.report()
    assert report[stage]["wall_max_us"] == pytest.approx(wall * 1e6)
    assert report[stage]["cpu_max_us"] == pytest.approx(cpu * 1e6)


def test_the_first_cycle_has_no_wait_before_it_to_excuse(monkeypatch):
    """The run's first cycle woke 11 ms late with the run-queue figures on: there is no end of
    a cycle before it to take its wait from, so none of the lateness is the host's (wake),
    whatever the figures of its stages say."""
    import hil.loop.stats as cycle_mod

    fake = FakeTimes()
    monkeypatch.setattr(cycle_mod, "time", fake)
    times = cycle_mod.StageTimes(lambda: b"0 5000000000 3\n")
    for name in cycle_mod.STAGES:
        times.enter(name)
        fake.spend(0.0001, 0.0001)
    times.end_cycle()
    times.settle()
    assert times.overrun(11 * MS) == "wake"
    assert times.last_host_s == 0.0


def test_the_steal_a_stage_is_excused_is_capped_at_the_time_it_was_not_seen_running(
        monkeypatch):
    """A stage that ran 100 ms of its 400 ms, on its CPU throughout, with a steal figure that
    grew faster than time: the host's share is the 300 ms it was not seen running, no more."""
    import hil.loop.stats as cycle_mod

    span = cycle_mod.StageSpan(wall=0.4, cpu=0.1, queued=0.0, kept=True)
    assert span.host_s(10.0) == pytest.approx(0.3)
    assert span.host_s(0.05) == pytest.approx(0.05)
    assert cycle_mod.StageSpan(wall=0.4, cpu=0.1, queued=0.02, kept=False).host_s(10.0) == 0.02
    assert cycle_mod.StageSpan(wall=0.4, cpu=0.1, queued=None, kept=False).host_s(10.0) == 0.0


def test_the_heap_is_frozen_inside_and_every_collection_is_timed():
    import gc

    from hil.loop.gc_pauses import GcPauses

    before = len(gc.callbacks)
    with GcPauses() as pauses:
        assert gc.get_freeze_count() > 1000  # what the test session had made is frozen
        garbage = [[i] for i in range(1000)]
        garbage.append(garbage)  # a cycle only the collector frees
        del garbage
        assert gc.collect() > 0
        assert pauses.collections >= 1 and 0 < pauses.max_s <= pauses.total_s
    assert gc.get_freeze_count() == 0 and len(gc.callbacks) == before
    counted = pauses.collections
    gc.collect()
    assert pauses.collections == counted  # no longer listening
    assert pauses.report()["gc_collections"] == counted


# --- the edges (mutation testing: each rule's boundary, in dyadic times that are exact) -----

def test_a_cycle_that_ends_exactly_at_the_next_slot_is_on_time():
    s = Schedule(0.25, 0.0)  # deadlines 0, 0.25, 0.5: exact in binary
    assert s.finish(0.25) == 0
    assert (s.slot, s.overruns) == (1, 0)
    assert s.finish(0.5) == 0 and s.slot == 2  # slot 1 ends as slot 2 starts: on time
    assert s.finish(0.9) == 1  # slot 2 ends after slot 3 (0.75) began: 3 skipped, 4 next
    assert s.finish(1.8) == 3  # slot 4 ends after 5, 6 and 7 began: 8 next (at 2.0)
    assert (s.slot, s.skipped, s.overruns, s.consecutive_overruns) == (8, 4, 2, 2)


def test_a_rearmed_watchdog_trips_again():
    w = Watchdog(WatchdogConfig(max_consecutive_overruns=2, max_cycle_s=1.0))
    w.check(0.01, "step")
    assert w.check(0.01, "step") is not None
    w.rearm()
    assert w.tripped is None
    w.check(0.01, "step")
    assert w.check(0.01, "step") == ("cycle watchdog: 2 overruns in a row owed to the "
                                     "bridge's own work (2 step)")


U = 2.0 ** -9
"""A time unit whose multiples (to 14) are exact in seconds and in the schedstat's ns."""


def owed(monkeypatch, spans, late=0.0, late_queued=None, collecting=None, stolen=None,
         skipped=None):
    """The cause ``StageTimes.overrun`` gives a cycle whose stages lived ``spans`` (name: wall,
    cpu, queued or None, kept; the other stages took no time), with the kernel's figures as a
    probe gives them; omitted arguments are left to ``overrun``'s defaults."""
    import hil.loop.stats as cycle_mod

    fake = FakeTimes()
    monkeypatch.setattr(cycle_mod, "time", fake)
    known = all(queued is not None for _, _, queued, _ in spans.values())
    sched = {"waited": 0, "slices": 0}

    def probe():
        if not known:
            return None
        return f"{round(fake.cpu * 1e9)} {sched['waited']} {sched['slices']}\n".encode()

    times = cycle_mod.StageTimes(probe)
    times.end_cycle()
    times.settle()
    if late_queued:
        sched["waited"] += round(late_queued * 1e9)
        sched["slices"] += 1
    for name in cycle_mod.STAGES:
        times.enter(name)
        wall, cpu, queued, kept = spans.get(name, (0.0, 0.0, 0.0, True))
        fake.spend(wall, cpu)
        sched["waited"] += round((queued or 0.0) * 1e9)
        sched["slices"] += 0 if kept else 1
    times.end_cycle()
    times.settle()
    assert set(times.report()) == set(cycle_mod.STAGES)  # every stage settled
    kwargs = {k: v for k, v in (("skipped", skipped), ("collecting", collecting),
                                ("stolen", stolen)) if v is not None}
    cause = times.overrun(late, **kwargs)
    assert times.overruns_by_cause == {cause: 1}
    return cause, times


def test_overrun_defaults_count_no_skipped_slot_and_no_collector(monkeypatch):
    cause, times = owed(monkeypatch, {"step": (8 * U, 8 * U, None, False)})
    assert cause == "step"
    assert times.skipped_by_cause == {"step": 0}


@pytest.mark.parametrize(("spans", "late", "late_queued", "collecting", "cause"), [
    # the collector: more than OFF_CPU of lateness and work, not half exactly
    ({"step": (8 * U, 8 * U, 0.0, True)}, 0.0, 0.0, 4 * U, "step"),
    ({"step": (8 * U, 8 * U, 0.0, True)}, 0.0, 0.0, 5 * U, "gc"),
    # a late wake-up: only when the lateness is more than the work
    ({"step": (8 * U, 8 * U, 0.0, True)}, 8 * U, 0.0, 0.0, "step"),
    ({"step": (4 * U, 4 * U, 0.0, True)}, 8 * U, 0.0, 0.0, "wake"),
    # ... the host's when the run-queue wait was OFF_CPU of the lateness or more
    ({"step": (2 * U, 2 * U, 0.0, True)}, 8 * U, 4 * U, 0.0, "host"),
    ({"step": (2 * U, 2 * U, 0.0, True)}, 8 * U, 3 * U, 0.0, "wake"),
    # the host's time of the whole cycle: more than OFF_CPU of it, not half exactly
    ({"step": (8 * U, 4 * U, 4 * U, False)}, 0.0, 0.0, 0.0, "step"),
    ({"step": (8 * U, 3 * U, 5 * U, False)}, 0.0, 0.0, 0.0, "host"),
    # an own stage off the CPU (less than OFF_CPU of it running) whose host time explains
    # OFF_CPU of the rest, though the cycle's host time is less than half of it
    ({"step": (12 * U, 2 * U, 5 * U, False)}, 0.0, 0.0, 0.0, "host"),   # 5 >= 10 / 2
    ({"step": (12 * U, 2 * U, 4 * U, False)}, 0.0, 0.0, 0.0, "step"),   # 4 < 10 / 2
    ({"journal": (8 * U, 2 * U, 3 * U, False)}, 0.0, 0.0, 0.0, "host"),  # 3 >= 6 / 2 exactly
    ({"step": (8 * U, 4 * U, 2 * U, False)}, 0.0, 0.0, 0.0, "step"),    # ran half: on the CPU
    ({"read": (12 * U, 2 * U, 5 * U, False)}, 0.0, 0.0, 0.0, "read"),   # a device's stage
    ({"write": (12 * U, 2 * U, 5 * U, False)}, 0.0, 0.0, 0.0, "write"),
])
def test_each_attribution_rule_at_its_boundary(monkeypatch, spans, late, late_queued,
                                               collecting, cause):
    assert owed(monkeypatch, spans, late, late_queued, collecting, stolen=0.0,
                skipped=1)[0] == cause


def test_the_steal_excused_to_one_stage_is_not_excused_again(monkeypatch):
    """11 units of steal; the step (12 long, 1 running, on its CPU) is excused 11, which is all
    of it: the journal (13 long, 7 running) gets none. The host's 11 are less than half of the
    cycle's 25, the journal is the longest and mostly ran: the journal's. Were the steal
    excused twice, the journal's 6 not seen running would make the host's 17: over half."""
    spans = {"step": (12 * U, 1 * U, 0.0, True), "journal": (13 * U, 7 * U, 0.0, True)}
    assert owed(monkeypatch, spans, stolen=11 * U)[0] == "journal"


def test_the_host_share_of_a_stage_on_its_cpu_is_its_wait_and_the_steal_it_can_hold():
    from hil.loop.stats import StageSpan

    # 400 long, 100 running, 50 queued: 250 not seen running or queued, steal capped there
    assert StageSpan(0.4, 0.1, 0.05, True).host_s(10.0) == pytest.approx(0.3)
    assert StageSpan(0.4, 0.1, 0.05, True).host_s(0.1) == pytest.approx(0.15)
