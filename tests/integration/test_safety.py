"""Safe on a real machine, with real processes on loopback: a stop by any signal keeps the
carried workpiece, bad remote commands are rejected while the run goes on, a half-open PLC is
left and named, a crashing or hanging cycle ends safely, and no helper outlives the bridge.

The scenarios taken by ``station`` run on both S7 profiles: the default (Modbus/TCP) and
``gantry-s7comm-emulated.toml`` (S7 communication); ``test_safety_s7comm.py`` has the rest of
the S7 communication's."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from hil_tools.bench import bounds
from pymodbus.client import ModbusTcpClient
from tables import emulated_io, io, plant

from hil.config import profile
from hil.station.contract import FORCED_OFF, MAGNET
from integration.procs import (
    HIL,
    MARGIN_S,
    RUN_S,
    Events,
    Process,
    read_journal,
    start_emulator,
    telemetry_endpoint,
    wait_until,
)
from integration.snap7_view import S7COMM
from integration.watchdog_polls import watch

P = profile.load()
COILS = io(P).coils
HOLDING = emulated_io(P).holding_registers
SIMULATED = ["--set", 'lfd.demonstration="simulation"']


@dataclass(frozen=True)
class Station:
    """A profile the shared scenarios run on, and what its bridge says."""

    profile: tuple[str, ...]
    """``hil run``'s ``--profile`` (none: the default)."""
    port_key: str
    emulator: str
    """How the bridge names the emulator it starts."""
    silent: str
    """The device fault a half-open PLC at ``{port}`` gives (a regular expression)."""
    left: str
    """What the bridge says as it leaves that connection for a new one (a regular expression):
    over Modbus/TCP the kernel accepts for the PLC, and the check's requests are kept waiting
    on the connection as any request's are, until the PLC has been silent for
    ``hil.station.connected.GIVE_UP_S``; S7 communication's connect already needs the PLC's
    answer (its ISO connection confirm)."""


STATIONS = [
    # the default profile's request timeout: its I/O budget, 80 % of the 10 ms cycle
    pytest.param(Station((), "modbus.port", "S7 emulator",
                         r"device fault: FC2 address 0 count 16: no reply within 8 ms; "
                         r"valves safe",
                         r"no reply within 8 ms; silent for 1\d{4} ms \(\d+ timeouts in a "
                         r"row\): connection closed"), id="modbus"),
    # each step of a connection within the I/O budget: 80 % of the 10 ms cycle
    pytest.param(Station(("--profile", S7COMM), "s7.port", "S7comm emulator",
                         r"device fault: connect to 127\.0\.0\.1:{port}: no ISO connection "
                         r"confirm within 8 ms \(reconnect in \d+ ms\); valves safe",
                         r"no ISO connection confirm within 8 ms \(reconnect in \d+ ms\)"),
                 id="s7comm"),
]


def bridge_for(port, out, *extra, env=None):
    return Process(["run", "--out", str(out), "--no-plots", "--timeout", str(RUN_S),
                    "--set", "station.start_emulator=false", "--set", f"modbus.port={port}",
                    *SIMULATED, *extra], "bridge", log=out / "bridge.log", env=env)


def coils(client):
    bits = client.read_coils(0, count=8, device_id=1).bits
    return {name: bits[address] for name, address in COILS.items()}


def holding(client, name):
    return client.read_holding_registers(0, count=10, device_id=1).registers[HOLDING[name]]




def sustained_drive(outputs, hold_s, timeout_s):
    """The first valve the PLC shows driven (``outputs()``: each output's state as the PLC
    drives it) in every poll for ``hold_s`` in a row."""
    deadline = time.monotonic() + timeout_s
    since: dict[str, float] = {}
    while time.monotonic() < deadline:
        now, c = time.monotonic(), outputs()
        since = {v: since.get(v, now) for v in FORCED_OFF if c[v]}
        held = [v for v, t in since.items() if now - t >= hold_s]
        if held:
            return held[0]
        time.sleep(0.005)
    raise AssertionError(f"no valve driven for {hold_s} s in a row within {timeout_s} s")


class Killed:
    """A plain subprocess for the ``procs`` list."""

    def __init__(self, popen):
        self.popen = popen

    def close(self):
        self.popen.kill()
        self.popen.wait(10)


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead; its parent has not reaped it yet
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_during_imitation_keeps_the_carried_workpiece(tmp_path, procs, sig, status):
    emulator, port = start_emulator()
    procs.append(emulator)
    bridge = bridge_for(port, tmp_path)
    procs.append(bridge)
    client = ModbusTcpClient("127.0.0.1", port=port, timeout=2)
    client.connect()
    procs.append(client)
    wait_until(lambda: holding(client, "workpiece_held") == 1, 90, "the workpiece picked")
    # carrying it, on its way: the same valve seen driven for 50 ms (a move, not a pulse of
    # the positioning near a state), and the signal right then
    driven = sustained_drive(lambda: coils(client), 0.05, 60)
    signalled_at = time.perf_counter()
    bridge.signal(sig)
    assert bridge.wait(30) == status, "\n".join(bridge.lines[-10:])
    name = signal.Signals(sig).name
    assert f"hil run: stopped by {name}; outputs left safe (valves centred, Z up, magnet as it " \
           f"was)" in bridge.lines
    assert not any("Traceback" in line for line in bridge.lines)
    c = coils(client)
    assert c[MAGNET] and not any(c[v] for v in FORCED_OFF), c
    assert holding(client, "workpiece_held") == 1
    # the journal: the cycle under way when the signal came drove that valve; the last cycle
    # is the stop's, its outputs the safe ones, the magnet on (the journal's clock is the
    # test's: CLOCK_MONOTONIC)
    _, records = read_journal(tmp_path / "journal.jsonl")
    under_way = [r for r in records if r["t"] <= signalled_at][-1]
    assert under_way["out"]["bits"][driven], under_way
    last = records[-1]
    assert last["cmd"] == ["stop"] and last["t"] > signalled_at, last
    assert last["out"]["bits"][MAGNET] is True
    assert not any(last["out"]["bits"][v] for v in FORCED_OFF), last["out"]
    assert last["slot"] - under_way["slot"] <= round(1.0 / P.cycle.period_s)  # within 1 s
    # and still so once the PLC watchdog has seen the heartbeat stop
    wait_until(lambda: holding(client, "status") & 2, 5, "the PLC's watchdog tripped")
    c = coils(client)
    assert c[MAGNET] and not any(c[v] for v in FORCED_OFF), c
    assert holding(client, "workpiece_held") == 1


def test_sigterm_of_a_default_run_leaves_no_child_behind(tmp_path, procs):
    bridge = Process(["run", "--out", str(tmp_path), "--no-plots"], "bridge")
    procs.append(bridge)
    pid = int(bridge.wait_for(r"S7 emulator \(pid (\d+)\)", 60).group(1))
    assert alive(pid)
    time.sleep(1.0)
    bridge.signal(signal.SIGTERM)
    assert bridge.wait(30) == 143
    wait_until(lambda: not alive(pid), 10, "the emulator gone")


JOURNAL_BEHIND_SLOTS = 5
"""The README's bound: the journal of a killed bridge ends at most this many slots before the
last state sample a subscriber got (``python -m hil_tools.bench.bounds journal`` prints the
figure's distribution, the same measurement)."""


@pytest.mark.parametrize("station", STATIONS)
def test_kill_9_of_the_bridge_takes_its_emulator_along_and_the_journal_replays(tmp_path,
                                                                               procs, station):
    bridge = Process(["run", *station.profile, "--out", str(tmp_path), "--no-plots",
                      *SIMULATED], "bridge")
    procs.append(bridge)
    pid = int(bridge.wait_for(rf"{station.emulator} \(pid (\d+)\)", 60).group(1))
    states = bounds.States(telemetry_endpoint(bridge))
    procs.append(states)
    # a second into the imitation: SIGKILL, then the newest state sample once none has come
    # for 0.5 s (those in flight at the kill arrived), against the journal's last record
    cut = bounds.kill_in_imitation(bridge, states, bridge.popen.pid, tmp_path, 1.0)
    wait_until(lambda: not alive(pid), 10, "the emulator gone with its parent")
    print(f"journal {cut.behind} slots behind the last state sample (slot "
          f"{cut.last_state_slot}; a sample every {cut.state_every} slots)")
    assert cut.last_state_slot > 0 and cut.behind <= JOURNAL_BEHIND_SLOTS, cut
    r = subprocess.run([*HIL, "replay", str(tmp_path / "journal.jsonl")], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "the run was cut" in r.stdout and "replay stopped there" in r.stdout
    assert re.search(rf"identical up to seq \d+ \(slot {cut.last_record_slot}\)", r.stdout)


def test_a_bridge_restarted_on_a_station_that_holds_a_workpiece_leaves_it_held(tmp_path,
                                                                             procs):
    """A bridge killed (-9) while it carries the workpiece, and a new one started on the same
    station (the S7 emulator in its own process, the real driver over Modbus/TCP): the new
    bridge's first outputs do not name the magnet (it never commanded it), none switches it
    off, and when its imitation begins it does not pick again but carries the workpiece it
    finds held. A client of the test's own sees the magnet on and the workpiece held every
    10 ms, from before the new bridge starts until after it stopped, 1.5 s into its carrying."""
    emulator, port = start_emulator()
    procs.append(emulator)
    (tmp_path / "first").mkdir()
    first = bridge_for(port, tmp_path / "first")
    procs.append(first)
    client = ModbusTcpClient("127.0.0.1", port=port, timeout=2)
    client.connect()
    procs.append(client)
    wait_until(lambda: holding(client, "workpiece_held") == 1, 90, "the workpiece picked")
    sustained_drive(lambda: coils(client), 0.05, 60)  # carrying it, on its way
    first.signal(signal.SIGKILL)
    first.wait(10)
    seen = []

    def look():
        c = coils(client)
        seen.append((c[MAGNET], holding(client, "workpiece_held")))

    look()
    (tmp_path / "second").mkdir()
    second = bridge_for(port, tmp_path / "second")
    procs.append(second)
    carried = "the station reports a workpiece held that this run never picked: no new pick"
    carrying_since = None
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:  # bounded: 90 s
        look()
        if carrying_since is None and any(carried in line for line in second.lines):
            carrying_since = time.monotonic()
        if carrying_since is not None and time.monotonic() - carrying_since > 1.5:
            break
        time.sleep(0.01)
    assert carrying_since is not None, "\n".join(second.lines[-10:])
    second.signal(signal.SIGINT)
    assert second.wait(30) == 130, "\n".join(second.lines[-10:])
    look()
    dropped = [i for i, (magnet, held) in enumerate(seen) if not magnet or held != 1]
    assert len(seen) > 150 and not dropped, (len(seen), dropped[:5])
    _, records = read_journal(tmp_path / "second" / "journal.jsonl")
    assert MAGNET not in records[0]["out"]["bits"], records[0]["out"]
    assert not any(r["out"]["bits"].get(MAGNET) is False for r in records)
    assert any(r["out"]["bits"].get(MAGNET) is True for r in records)  # it carried it
    c = coils(client)
    assert c[MAGNET] and not any(c[v] for v in FORCED_OFF), c


def test_bad_remote_commands_during_closed_loop_imitation_are_rejected(tmp_path, procs):
    bridge = Process(["run", "--out", str(tmp_path), "--no-plots", *SIMULATED,
                      "--set", 'lfd.imitation="closed_loop"'], "bridge", log=tmp_path / "log")
    procs.append(bridge)
    events = Events(telemetry_endpoint(bridge))
    procs.append(events)
    events.wait_event(r"imitation of", 60)
    payloads = [b"target x=abc", b"target x=800", b"target y=-1", b"", os.urandom(10240)]
    for payload in payloads:
        events.put("hil/gantry1/command", payload)
    assert bridge.wait(RUN_S + MARGIN_S) == 0, "\n".join(bridge.lines[-15:])
    output = "\n".join(bridge.lines)
    assert "Traceback" not in output
    texts = [m["text"] for m in events.of("event") if m["text"].startswith("command rejected")]
    assert texts[:4] == [
        "command rejected: 'target x=abc': 'abc' is not a number of mm (from anyone)",
        "command rejected: 'target x=800': x 800 mm is outside 0..700 mm (from anyone)",
        "command rejected: 'target y=-1': y -1 mm is outside 0..500 mm (from anyone)",
        "command rejected: an empty command (from anyone)"]
    assert texts[4].startswith("command rejected: 10240 bytes")
    assert len(texts) == 5


@pytest.mark.parametrize("station", STATIONS)
def test_a_half_open_plc_is_left_named_and_retried(tmp_path, procs, station):
    server = subprocess.Popen([sys.executable, str(Path(__file__).with_name("silent_plc.py")),
                               "--seconds", "60"], stdout=subprocess.PIPE, text=True)
    procs.append(Killed(server))
    port = int(server.stdout.readline().rsplit(":", 1)[1])
    started = time.monotonic()
    r = subprocess.run([*HIL, "run", *station.profile, "--out", str(tmp_path), "--no-plots",
                        "--timeout", "14", "--set", "station.start_emulator=false", "--set",
                        f"{station.port_key}={port}"], capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - started
    server.kill()
    connections = [line for line in server.stdout.read().splitlines()
                   if line.startswith("connection")]
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    assert len(connections) >= 2, connections
    assert re.search(station.silent.replace("{port}", str(port)), r.stdout), r.stdout
    journal = (tmp_path / "journal.jsonl").read_text()
    assert re.search(station.left, journal), journal[-2000:]
    assert r.stderr.strip().splitlines()[-1].startswith("hil run: ended in FAULT: device: ")
    assert elapsed < 40


def test_a_crash_inside_a_cycle_ends_the_run_safely_in_one_line(tmp_path, procs):
    emulator, port = start_emulator()
    procs.append(emulator)
    injection = {"stage": "step", "action": "raise", "phase": "IMITATE", "after_s": 0}
    bridge = bridge_for(port, tmp_path, env={"HIL_FAULT_INJECTION": json.dumps(injection)})
    procs.append(bridge)
    client = ModbusTcpClient("127.0.0.1", port=port, timeout=2)
    client.connect()
    procs.append(client)
    assert bridge.wait(RUN_S + MARGIN_S) == 1
    out = "\n".join(bridge.lines)
    assert "Traceback" not in out
    last = bridge.lines[-1]
    assert last.startswith("hil run: stopped: InjectedFault in the step stage at slot ")
    assert "outputs left safe (valves centred, Z up, magnet as it was)" in last
    assert (tmp_path / "crash.txt").read_text().startswith("Traceback")
    c = coils(client)
    assert not any(c[v] for v in FORCED_OFF)
    r = subprocess.run([*HIL, "replay", str(tmp_path / "journal.jsonl")], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "the run stopped at seq" in r.stdout, r.stdout + r.stderr


def test_a_hung_cycle_the_plc_drops_the_valves_and_the_bridge_says_so(tmp_path, procs):
    emulator, port = start_emulator()
    procs.append(emulator)
    hang_s = 1.5
    # a second into the imitation the carriage is on its way to the first state
    injection = {"stage": "step", "action": "hang", "phase": "IMITATE", "after_s": 1.0,
                 "seconds": hang_s}
    bridge = bridge_for(port, tmp_path, env={"HIL_FAULT_INJECTION": json.dumps(injection)})
    procs.append(bridge)
    events = Events(telemetry_endpoint(bridge))
    procs.append(events)
    client = ModbusTcpClient("127.0.0.1", port=port, timeout=2)
    client.connect()
    procs.append(client)
    events.wait_event(r"phase IMITATE", 90)

    def read():  # the heartbeat and the status in one request, then the coils
        words = client.read_holding_registers(0, count=max(HOLDING.values()) + 1,
                                              device_id=1).registers
        c = coils(client)
        return (words[HOLDING["heartbeat"]], bool(words[HOLDING["status"]] & 2),
                any(c[v] for v in FORCED_OFF))

    # the PLC, polled back to back from the imitation's start until its watchdog trips
    trip, since_beat = watch(read, [], hang_s + 4)
    watchdog_s = P.plc.watchdog_s
    print(f"tripped {trip.at_least_s:.4f}-{trip.at_most_s:.4f} s after the last heartbeat's "
          f"write (watchdog {watchdog_s * 1000:.0f} ms)")
    assert trip.at_most_s > watchdog_s, trip
    assert trip.at_least_s < watchdog_s + plant(P).step_s, trip  # the emulator's scan
    assert any(p.driven for p in since_beat[:-1]), "no valve driven when the cycle hung"
    assert trip.tripped.driven is False and coils(client)[MAGNET]  # the workpiece held
    stall = events.wait_event(r"^cycle stalled: slot \d+ has been in its step stage for", 5)
    assert stall["slot"] > 0
    events.wait_event(r"phase FAULT: fault: cycle watchdog: one cycle took", 5)
    events.wait_event(r"phase HOLD", 5)
    bridge.signal(signal.SIGINT)
    assert bridge.wait(30) == 130
