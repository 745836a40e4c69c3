"""A busy host is not a fault, a silent station is: the bridge's own emulator (a child of
``hil run``, its own process) starved of the CPU on purpose rides through, the same emulator
stopped for a second (SIGSTOP) faults, named, ``io_fault_after_ms`` after its last reply."""

import contextlib
import json
import multiprocessing
import os
import signal
import time

from hil.config import profile
from hil.station.contract import FORCED_OFF
from integration.procs import MARGIN_S, RUN_S, Events, Process, read_journal, telemetry_endpoint

P = profile.load()
SIMULATED = ["--set", 'lfd.demonstration="simulation"']


def imitating(out, procs, *extra):
    """``hil run`` with the default profile (it starts its own emulator), half a second into
    its imitation: the bridge, its emulator's pid (from the first line), a subscriber."""
    run = Process(["run", "--out", str(out), "--no-plots", "--timeout", str(RUN_S), *SIMULATED,
                   *extra], "bridge", log=out / "bridge.log")
    procs.append(run)
    pid = int(run.wait_for(r"S7 emulator \(pid (\d+)\)", 60).group(1))
    events = Events(telemetry_endpoint(run))
    procs.append(events)
    events.wait_event(r"phase SIMULATE", 60)
    time.sleep(0.5)
    return run, pid, events


def threads(pid):
    return [int(t) for t in os.listdir(f"/proc/{pid}/task")]


def spin(until):
    while time.monotonic() < until:
        pass


IO_FAULT_AFTER_MS = 60
"""The starved test's limit: well below the outages a starved emulator makes here (it gets a
slice every 40-130 ms), so each of them would fault if the host's time were the station's."""


def test_an_emulator_starved_of_the_cpu_is_the_hosts_and_the_run_rides_through(tmp_path, procs):
    run, emulator, events = imitating(tmp_path, procs, "--set",
                                      f"cycle.io_fault_after_ms={IO_FAULT_AFTER_MS}")
    # the emulator on one CPU with two busy processes, itself in the scheduler's idle class
    # (it runs when nothing else wants that CPU) and its session's autogroup at the lowest
    # weight (else the kernel shares the CPU between sessions first): runnable, hardly ever
    # running, for 0.8 s (below the second after which the driver gives a connection up)
    cpu = min(os.sched_getaffinity(emulator))
    context = multiprocessing.get_context("fork")
    hogs = [context.Process(target=spin, args=(time.monotonic() + 0.8,)) for _ in range(2)]
    for hog in hogs:
        hog.start()
        os.sched_setaffinity(hog.pid, {cpu})
    try:
        with contextlib.suppress(OSError), open(f"/proc/{emulator}/autogroup", "w") as group:
            group.write("19")
        for tid in threads(emulator):
            with contextlib.suppress(ProcessLookupError):
                os.sched_setaffinity(tid, {cpu})
                os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
        for hog in hogs:
            hog.join(10)
    finally:
        for hog in hogs:
            hog.kill()
            hog.join(5)
        with contextlib.suppress(OSError), open(f"/proc/{emulator}/autogroup", "w") as group:
            group.write("0")
        for tid in threads(emulator):
            with contextlib.suppress(ProcessLookupError):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                os.sched_setaffinity(tid, os.sched_getaffinity(0))
    assert run.wait(RUN_S + MARGIN_S) == 0, "\n".join(run.lines[-20:])
    texts = [m["text"] for m in events.of("event")]
    assert not any(t.startswith("phase FAULT") for t in texts), texts
    # the outages happened, and were seen as the host's
    backs = [t for t in texts if t.startswith("device back after")]
    assert any("its process on this host waited for the CPU" in t for t in backs), backs
    longest = max(int(t.split("after ")[1].split(" ms")[0]) for t in backs)
    assert longest > IO_FAULT_AFTER_MS, backs
    # valves safe in every cycle without a good read
    _, records = read_journal(tmp_path / "journal.jsonl")
    failed = [r for r in records if not r["in"]["ok"]]
    assert failed and not any(r["out"]["bits"][v] for r in failed for v in FORCED_OFF)
    # the journal's own evidence: cycles silent for the limit or longer (the slots since the
    # last that read well), each kept from a FAULT by the host's wait it records (silent minus
    # the host's share below the limit; a fixed share, such as 100 ms, depends on the host)
    limit_s = IO_FAULT_AFTER_MS / 1000
    would_fault = list(silent_beyond(records, limit_s))
    assert would_fault, "no cycle was silent for the limit: the CPU was not starved"
    assert all(host_s > silent_s - limit_s for silent_s, host_s in would_fault), would_fault


def silent_beyond(records, limit_s):
    """(silent_s, host_s) of each failed read of the journal silent for ``limit_s`` or more."""
    first = None
    for r in records:
        if r["in"]["ok"]:
            first = None
            continue
        first = r["slot"] if first is None else first
        silent_s = (r["slot"] - first + 1) * P.cycle.period_s
        if silent_s >= limit_s - 1e-9:
            yield silent_s, r["in"].get("host_s", 0.0)


def test_an_emulator_that_stops_answering_faults_io_fault_after_its_last_reply(tmp_path, procs):
    run, emulator, events = imitating(tmp_path, procs)
    os.kill(emulator, signal.SIGSTOP)  # stopped: not waiting for the CPU, not answering
    try:
        fault = events.wait_event(r"phase FAULT: fault: device: ", 10)
        time.sleep(1.0)
    finally:
        os.kill(emulator, signal.SIGCONT)
    events.wait_event(r"phase HOLD", 10)
    run.signal(signal.SIGINT)
    assert run.wait(30 + MARGIN_S) == 130
    _, records = read_journal(tmp_path / "journal.jsonl")
    first_bad = next(i for i, r in enumerate(records) if r.get("in") and not r["in"]["ok"])
    last_good = records[first_bad - 1]
    assert last_good["in"]["ok"]
    # faulted once the last good read is io_fault_after_ms old, not before; a slot later at
    # most (a slot the host made the loop skip)
    faulted_s = (fault["slot"] - last_good["slot"]) * P.cycle.period_s
    limit_s = P.cycle.io_fault_after_s
    assert limit_s - 1e-9 <= faulted_s <= limit_s + 2 * P.cycle.period_s, faulted_s
    assert "; silent for" in fault["text"] and "waited" not in fault["text"], fault["text"]
    # the valves safe from the first cycle that did not read
    outage = [r for r in records[first_bad:] if r["slot"] <= fault["slot"]]
    assert outage and not any(r["out"]["bits"][v] for r in outage for v in FORCED_OFF)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stats"]["cycles"] > 0
