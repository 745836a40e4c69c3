"""``hil bench cycle`` where it does not depend on timing: the loop it measures is the real
runtime with the null device and program, the I/O clients count a late reply as a fault and
never as good time, and the targets are judged and named (``--check``)."""

import collections
import time

import pytest
from hil_tools.bench import (
    BenchTarget,
    io_turns,
    loops,
    missed_lines,
    modbus_io,
    parse_limits,
    verdicts,
)
from hil_tools.bench import cycle as bench
from modbus_fakes import exception_reply, good_reply

from hil.errors import UserError
from hil.loop.runtime import Runtime
from hil.station.contract import safe_image


class RecordingDevice(loops.NullDevice):
    def __init__(self):
        super().__init__()
        self.written = []

    def write(self, outputs):
        self.written.append(outputs)


@pytest.mark.parametrize("spin_s", [200e-6, 0.0])
def test_the_runtime_loop_is_the_real_runtime_with_the_null_device_and_program(spin_s):
    profile = loops.cycle_profile(10.0)
    device = RecordingDevice()
    into = loops.LoopRun()
    runtime = loops.runtime_block(profile, 20, into, spin_s, device=device)
    assert isinstance(runtime, Runtime) and runtime.clock.spin_s == spin_s
    program = runtime.program
    assert isinstance(program, loops.NullProgram)
    cycles = runtime.stats.cycles
    # every slot either ran a cycle or was skipped, up to the 20 asked for
    assert cycles + runtime.schedule.skipped == runtime.schedule.slot == 20
    # each cycle stepped the program once and wrote what it returned; then the safe outputs
    assert len(program.slots) == cycles and program.slots == sorted(set(program.slots))
    assert len(device.written) == cycles + 1
    assert all(out is program.outputs for out in device.written[:-1])
    assert device.written[-1] is not program.outputs
    assert device.written[-1].bits == safe_image(program.outputs).bits
    # the figures are the runtime's own: its lateness samples, CPU over whole cycles
    assert into.lateness == runtime.stats.lateness.values().tolist()
    assert len(into.wake_return) == cycles
    assert into.cpu_cycles == cycles - 1 and into.cpu_s > 0
    figures = into.figures(profile.cycle.period_s)
    assert figures["cycles"] == cycles and figures["skipped_slots"] == runtime.schedule.skipped
    assert figures["cpu_us_per_cycle"] > 0 and "wake_return_p50_us" in figures


def test_every_loop_is_measured_with_the_keys_and_what_its_design_guarantees():
    measured = loops.measure_loops(10.0, 0.2, blocks=2)
    assert set(measured) == {"naive_sleep", "sleep_until", "sleep_then_spin", "runtime",
                          "runtime_no_spin"}
    for name, f in measured.items():
        for key in ("lateness_p50_us", "lateness_p99_us", "lateness_max_us",
                    "cpu_us_per_cycle", "cpu_share_pct", "period_error_pct"):
            assert isinstance(f[key], float), (name, key)
        assert f["cycles"] + f["skipped_slots"] == 20, name  # 2 blocks of 10 slots
        # no loop wakes before its deadline: sleep rounds up, the spin waits for it
        assert 0 <= f["lateness_p50_us"] <= f["lateness_p99_us"] <= f["lateness_max_us"], name
        assert f["cpu_us_per_cycle"] > 0, name
    # a period of sleep after the work: every period is longer than asked
    assert measured["naive_sleep"]["period_error_pct"] > 0


@pytest.mark.parametrize("loop", [loops.sleep_until, loops.sleep_then_spin])
def test_a_baseline_loop_that_overruns_keeps_to_its_slots(monkeypatch, loop):
    """The work of the 4th cycle takes 2.5 periods: the loop skips the two slots it overran
    (more if the host stalls it too) and runs the rest, so cycles and skipped slots add up to
    the block's slots (as the runtime's block does); an overrun in the last slot counts no
    slot beyond the block."""
    profile = loops.cycle_profile(10.0)
    for slow_at in (3, 9):
        calls = []

        def work(slow_at=slow_at, calls=calls):
            calls.append(1)
            if len(calls) == slow_at + 1:
                time.sleep(0.025)

        monkeypatch.setattr(loops, "work", work)
        into = loops.LoopRun()
        loop(profile, 10, into)
        f = into.figures(profile.cycle.period_s)
        assert f["cycles"] + f["skipped_slots"] == 10, (slow_at, f)
        assert f["skipped_slots"] >= (2 if slow_at == 3 else 0), (slow_at, f)  # or a stall


def slow_and_failing(delay_s):
    """Per connection: the 2nd and 4th FC 15 (the last request of a cycle) answered after
    ``delay_s``, the 6th FC 16 with exception 4 (the cycle's writes stop there)."""
    counts = collections.Counter()

    def script(req):
        counts[req.connection, req.function] += 1
        n = counts[req.connection, req.function]
        if req.function == 15 and n in (2, 4):
            time.sleep(delay_s)
        if req.function == 16 and n == 6:
            return [exception_reply(req, 4)]
        return [good_reply(req)]

    return script


@pytest.mark.parametrize("client", ["raw", "pymodbus", "driver"])
def test_a_reply_later_than_the_production_timeout_is_a_fault_not_good_time(plc, client):
    # a 1 s period: the production timeout of an unpipelined request is 0.4 s (80 % of the
    # cycle, half for the read, half for the write), far above a host stall; the slow reply
    # comes 0.2 s after it, and the driver's next read still gets its reply 0.2 s early
    server = plc(slow_and_failing(0.6))
    driver = modbus_io.s7_device(server.port, 1000.0, "modbus.pipeline=false")
    assert driver.timeout_s == pytest.approx(0.4)
    spans = modbus_io.spans_of(driver)
    clients = {"driver": lambda: io_turns.DriverIo(driver),
               "raw": lambda: modbus_io.RawIo(server.port, driver.timeout_s, spans),
               "pymodbus": lambda: modbus_io.PymodbusIo(server.port, driver.timeout_s, spans)}
    if client != "driver":
        driver.shutdown()  # the fake serves one connection at a time
    io = clients[client]()
    run = io_turns.IoRun()
    try:
        io_turns.io_block(io, 7, run)
    finally:
        io.close()
    figures = run.figures()
    assert (figures["good"], figures["faults"], figures["late"]) == (4, 3, 2), figures
    assert max(run.good) < 0.6  # no late cycle among the good ones
    middle = sorted(run.good)[1:3]  # the median of the four good cycles, and of no other
    assert figures["p50_us"] == pytest.approx(sum(middle) / 2 * 1e6)


def test_a_target_is_met_at_most_its_limit_and_a_missed_one_is_named_with_its_figure():
    targets = {"ratio": BenchTarget("the ratio", "ratio", 1.3),
               "error": BenchTarget("the error", "loops.runtime.error", 0.01, magnitude=True),
               "gone": BenchTarget("a figure", "loops.gone.p50", 5.0)}
    figures = {"ratio": 1.3000001, "loops": {"runtime": {"error": -0.02}, "gone": {"p50": None}}}
    judged = verdicts(figures, targets, {})
    assert [v["met"] for v in judged.values()] == [False, False, False]
    assert judged["error"]["figure"] == 0.02
    lines = missed_lines("cycle", judged)
    assert lines == ["hil bench cycle: target ratio missed: the ratio 1.3 (target at most 1.3)",
                     "hil bench cycle: target error missed: the error 0.02 (target at most "
                     "0.01)",
                     "hil bench cycle: target gone missed: a figure not measured (target at "
                     "most 5)"]
    moved = verdicts(figures, targets, {"ratio": 1.31, "error": 0.02})
    assert (moved["ratio"]["met"], moved["error"]["met"], moved["gone"]["met"]) == (
        True, True, False)
    assert [line.split()[4] for line in missed_lines("cycle", moved)] == ["gone"]
    figures["ratio"] = 1.29
    assert verdicts(figures, targets, {})["ratio"]["met"]


@pytest.mark.parametrize(("given", "needle"), [
    ("foxglove_ratio", "--target foxglove_ratio: expected NAME=VALUE with NAME one of"),
    ("latency=3", "--target latency=3: expected NAME=VALUE with NAME one of"),
    ("foxglove_ratio=fast", "--target foxglove_ratio=fast: 'fast' is not a number"),
    ("foxglove_ratio=nan", "'nan' is not a number"),
])
def test_a_target_given_wrong_is_named(given, needle):
    with pytest.raises(UserError, match=needle):
        parse_limits([given], bench.TARGETS, "cycle")
    assert parse_limits(["foxglove_ratio=12.5", "io_ratio_vs_raw=2"], bench.TARGETS,
                        "cycle") == {"foxglove_ratio": 12.5, "io_ratio_vs_raw": 2.0}
    with pytest.raises(UserError, match="hil bench cells has no targets"):
        parse_limits(["x=1"], None, "cells")



LOOP_TARGETS = ("lateness_ratio_vs_sleep_then_spin", "cpu_ratio_vs_sleep_then_spin",
                "busy_over_sleep_then_spin_us")


def loop_verdicts(loops):
    targets = {name: bench.TARGETS[name] for name in LOOP_TARGETS}
    return verdicts(bench.loop_figures(loops), targets, {})


def test_a_sleep_after_the_wait_makes_check_fail_naming_the_runtimes_time_to_its_cycles_end(
        monkeypatch):
    """3 ms slept after the runtime's wait, on purpose: the wake-up and the CPU are as before,
    the time from the wake-up to the cycle's end is not, and the target on it names it."""
    from hil.loop.clock import RealClock

    waited = RealClock.wait_until

    def wait_then_sleep(self, deadline, meanwhile=None):
        woke = waited(self, deadline, meanwhile)
        time.sleep(0.003)
        return woke

    monkeypatch.setattr(RealClock, "wait_until", wait_then_sleep)
    judged = loop_verdicts(loops.measure_loops(10.0, 0.4, blocks=2))
    assert judged["busy_over_sleep_then_spin_us"]["figure"] > 3000
    lines = missed_lines("cycle", judged)
    assert any(line.startswith("hil bench cycle: target busy_over_sleep_then_spin_us missed: "
                               "the runtime's time from the wake-up to the end of its cycle")
               for line in lines), lines


def test_cpu_the_runtime_burns_in_its_cycle_makes_check_fail_naming_it(monkeypatch):
    """The runtime's cycle made to burn 300 us more CPU, on purpose (its commands taken
    slowly): its CPU a cycle beside the bare loop of its wait passes the 1.3x target."""
    taken = Runtime._take_commands

    def slowly(self, slot):
        until = time.thread_time() + 300e-6
        while time.thread_time() < until:
            pass
        return taken(self, slot)

    monkeypatch.setattr(Runtime, "_take_commands", slowly)
    judged = loop_verdicts(loops.measure_loops(10.0, 0.4, blocks=2))
    assert not judged["cpu_ratio_vs_sleep_then_spin"]["met"], judged
    assert any(" cpu_ratio_vs_sleep_then_spin missed: " in line
               for line in missed_lines("cycle", judged))


def test_a_hand_off_that_encodes_in_the_cycle_makes_check_fail_naming_it(monkeypatch):
    """Telemetry.publish made to encode and serialise the sample in the caller's thread, on
    purpose: the hand-off costs what putting it in the cycle does, past the 0.5 target."""
    import json

    from hil.comms.telemetry import Telemetry

    queued = Telemetry.publish

    def encoding(self, kind, payload, encode=None):
        message = encode(payload) if encode is not None else payload
        queued(self, kind, json.loads(json.dumps(message)))

    monkeypatch.setattr(Telemetry, "publish", encoding)
    figures = bench.publish_cost(0.002, 300)
    target = {"publish_ratio_vs_put_in_cycle": bench.TARGETS["publish_ratio_vs_put_in_cycle"]}
    judged = verdicts(figures, target, {})
    assert not judged["publish_ratio_vs_put_in_cycle"]["met"], figures
    assert missed_lines("cycle", judged)[0].startswith(
        "hil bench cycle: target publish_ratio_vs_put_in_cycle missed: the state sample's "
        "hand-off in the cycle")


def test_a_foxglove_view_that_holds_the_interpreter_makes_check_fail(monkeypatch):
    """The live view's server given a Python thread of its own that holds the interpreter 4 ms
    in every 5 (as a server pushing in pure Python on its own schedule would), on purpose: the
    bridge's cycles wait for it and the view's target names it. The thread holds it in a C
    call that keeps the interpreter and sleeps (libc's ``usleep`` through ``ctypes.PyDLL``),
    not by spinning: a spinning holder beside busy processes gets little CPU and holds the
    interpreter little, and the break would not be the one meant."""
    import ctypes
    import threading

    import foxglove

    keeps_the_interpreter = ctypes.PyDLL(None)

    started = foxglove.start_server

    class Holding:
        def __init__(self, server):
            self.server, self.port = server, server.port
            self.stopping = threading.Event()
            self.thread = threading.Thread(target=self.hold, daemon=True)
            self.thread.start()

        def hold(self):
            while not self.stopping.wait(0.001):
                keeps_the_interpreter.usleep(4000)

        def stop(self):
            self.stopping.set()
            self.thread.join(5)
            self.server.stop()

    monkeypatch.setattr(foxglove, "start_server", lambda **kw: Holding(started(**kw)))
    figures = bench.foxglove_comparison(10.0, 1.0, 1)
    judged = verdicts(figures, {"foxglove_ratio": bench.TARGETS["foxglove_ratio"]}, {})
    assert figures["foxglove_messages"] > 0
    assert not judged["foxglove_ratio"]["met"], figures
    assert missed_lines("cycle", judged)[0].startswith(
        "hil bench cycle: target foxglove_ratio missed: the bridge's time from the deadline")


def test_a_target_at_least_its_limit_is_named_so():
    targets = {"trips": BenchTarget("round trips a good cycle", "trips", 2.0, at_least=True)}
    assert verdicts({"trips": 2.0}, targets, {})["trips"]["met"]
    judged = verdicts({"trips": 1.5}, targets, {})
    assert not judged["trips"]["met"]
    assert missed_lines("cycle", judged) == [
        "hil bench cycle: target trips missed: round trips a good cycle 1.5 (target at least 2)"]
    assert not verdicts({"trips": None}, targets, {})["trips"]["met"]
