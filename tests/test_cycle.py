"""The cycle: slot bookkeeping, the missed-slot policy, the watchdog, virtual time."""

import pytest

from hil import profile
from hil.contract import BRIDGE_WORDS, INPUT_BITS
from hil.cycle import RealClock, Samples, Schedule, VirtualClock, Watchdog, WatchdogConfig
from hil.image import InputImage, OutputImage
from hil.lfd import Program
from hil.runtime import Runtime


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


def test_watchdog_consecutive_and_single_long_cycle():
    w = Watchdog(WatchdogConfig(max_consecutive_overruns=3, max_cycle_s=0.05))
    s = Schedule(0.01, 0.0)
    for _ in range(2):
        s.finish(s.deadline() + 0.015)
        assert w.check(s, 0.015) is None
    s.finish(s.deadline() + 0.015)
    assert w.check(s, 0.015) == "cycle watchdog: 3 overruns in a row"
    assert w.check(s, 0.015) is None  # reported once
    w.rearm()
    assert "one cycle took 60.0 ms" in w.check(Schedule(0.01, 0.0), 0.06)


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
    """A device whose reads take virtual time: ``delays[slot]`` seconds."""

    def __init__(self, clock, delays, image):
        self.clock, self.delays, self.image = clock, delays, image
        self.written = []
        self.reads = 0

    def read(self):
        self.clock.t += self.delays.get(self.reads, 0.0)
        self.reads += 1
        return self.image

    def write(self, outputs: OutputImage):
        self.written.append(outputs)


def station_image():
    bits = dict.fromkeys(INPUT_BITS, False)
    bits.update(x_at_min=True, y_at_min=True, z_up=True, air_ok=True)
    data = dict.fromkeys(BRIDGE_WORDS, 0)
    return InputImage(bits, {"x_position": 0, "y_position": 0}, data)


def test_runtime_skips_counts_and_trips_the_watchdog_in_virtual_time():
    p = profile.load(overrides=["cycle.max_consecutive_overruns=3"])
    clock = VirtualClock()
    # cycle 5 takes 25 ms (skips 2 slots); cycles 10-12 each take 15 ms (3 overruns in a row)
    delays = {5: 0.025, 10: 0.015, 11: 0.015, 12: 0.015}
    device = SlowDevice(clock, delays, station_image())
    program = Program(p)
    rt = Runtime(program, device, clock)
    stats = rt.run(max_seconds=0.3)
    assert stats["skipped_slots"] == 2 + 3
    assert stats["overruns"] == 4
    # every overrun and every slot it skipped is owed to one cause (which one is measured on
    # the wall and CPU clocks, not on this virtual one)
    assert sum(stats["overruns_by_cause"].values()) == 4
    assert sum(stats["skipped_by_cause"].values()) == 5
    assert set(stats["skipped_by_cause"]) == set(stats["overruns_by_cause"])
    # FAULT, then HOLD (the condition is gone) until an operator resumes
    assert program.phase.name == "HOLD"
    assert program.fault == "cycle watchdog: 3 overruns in a row"
    assert any(t == "phase FAULT: fault: cycle watchdog: 3 overruns in a row"
               for _, t in program.events)
    # from the tripping cycle on, every valve output is off
    valves = ("x_extend", "x_retract", "y_extend", "y_retract", "z_down")
    assert all(not any(o.bits[v] for v in valves) for o in device.written[13:])


class FakeTimes:
    """perf_counter and thread_time under the test's control."""

    def __init__(self):
        self.wall = 0.0
        self.cpu = 0.0

    def perf_counter(self):
        return self.wall

    def thread_time(self):
        return self.cpu

    def spend(self, wall, cpu):
        self.wall += wall
        self.cpu += cpu


@pytest.mark.parametrize(("stage", "wall", "cpu", "lateness", "collecting", "cause"), [
    ("step", 0.012, 0.011, 0.0, 0.0, "step"),    # the bridge's own work, on the CPU
    ("journal", 0.012, 0.011, 0.0, 0.008, "gc"),  # the collector's pause, in any stage
    ("journal", 0.012, 0.011, 0.0, 0.002, "journal"),  # a short pause does not explain it
    ("read", 0.012, 0.0001, 0.0, 0.009, "gc"),
    ("step", 0.002, 0.002, 0.011, 0.011, "gc"),  # late because the collector paused the wait
    ("step", 0.012, 0.001, 0.0, 0.0, "host"),        # the step's thread did not run: the host
    ("journal", 0.012, 0.0005, 0.0, 0.0, "host"),
    ("read", 0.012, 0.0001, 0.0, 0.0, "read"),       # waiting for the device
    ("write", 0.012, 0.0001, 0.0, 0.0, "write"),
    ("step", 0.002, 0.002, 0.011, 0.0, "host"),      # woke 11 ms late: the wait, not the work
])
def test_an_overrun_is_owed_to_its_stage_or_to_the_host(monkeypatch, stage, wall, cpu,
                                                        lateness, collecting, cause):
    import hil.cycle as cycle_mod

    fake = FakeTimes()
    monkeypatch.setattr(cycle_mod, "time", fake)
    times = cycle_mod.StageTimes()
    for name in cycle_mod.STAGES:
        times.enter(name)
        fake.spend(wall, cpu) if name == stage else fake.spend(0.0001, 0.0001)
    times.end_cycle()
    assert times.overrun(lateness, skipped=3, collecting=collecting) == cause
    assert times.overruns_by_cause == {cause: 1}
    assert times.skipped_by_cause == {cause: 3}
    report = times.report()
    assert report[stage]["wall_max_us"] == pytest.approx(wall * 1e6)
    assert report[stage]["cpu_max_us"] == pytest.approx(cpu * 1e6)


def test_the_heap_is_frozen_inside_and_every_collection_is_timed():
    import gc

    from hil.gc_pauses import GcPauses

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
