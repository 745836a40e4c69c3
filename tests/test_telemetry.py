"""Telemetry on a real Zenoh session (loopback, scouting off): never blocks, counts drops,
serves its queryables, takes commands."""

import json
import time

import zenoh

from hil import profile
from hil.telemetry import Telemetry, session_config


def telemetry(queue=256):
    p = profile.load(overrides=[f"telemetry.queue={queue}"])
    return Telemetry(p.telemetry, "t1", {"station": {"name": "t1"}}, lambda: {"phase": "HOME"})


def client(t):
    return zenoh.open(session_config("client", [], t.endpoints))


def test_a_full_queue_drops_and_counts_without_waiting():
    t = telemetry(queue=4)
    try:
        for k in range(100):  # no flush: only the publisher's 100 ms idle wake-up could drain
            t.publish("state", {"k": k})
        assert t.dropped + len(t._queue) + t.published == 100  # every sample accounted for
        assert t.dropped >= 92  # at most one drain of 4 can have happened meanwhile
    finally:
        t.close()


def test_samples_arrive_with_sequence_numbers_and_commands_come_back():
    t = telemetry()
    c = client(t)
    got = []
    sub = c.declare_subscriber("hil/t1/**", lambda s: got.append(json.loads(
        s.payload.to_string())))
    try:
        time.sleep(0.3)
        for k in range(5):
            t.publish("event", {"text": f"e{k}"})
        t.flush()
        deadline = time.monotonic() + 5
        while len(got) < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert [m["seq"] for m in got] == [0, 1, 2, 3, 4]
        replies = list(c.get("hil/t1/profile", timeout=5))
        assert json.loads(replies[0].ok.payload.to_string()) == {"station": {"name": "t1"}}
        status = list(c.get("hil/t1/status", timeout=5))
        assert json.loads(status[0].ok.payload.to_string()) == {"phase": "HOME"}
        c.put("hil/t1/command", "resume")
        deadline = time.monotonic() + 5
        commands = ()
        while not commands and time.monotonic() < deadline:
            commands = t.commands()
            time.sleep(0.02)
        assert commands == ("resume",)
        assert t.commands() == ()  # non-blocking, nothing left
    finally:
        sub.undeclare()
        c.close()
        t.close()
        t.close()  # twice is fine
