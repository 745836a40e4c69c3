"""What Foxglove users look at: the MCAP recording of a run, ``hil export``, and the live
Foxglove WebSocket view, read by the ``mcap`` library and by a WebSocket client of the test's
own that speaks the protocol (not foxglove-sdk's)."""

import json
import struct
import subprocess
from collections import Counter
from pathlib import Path

import jsonschema
from mcap.reader import make_reader
from websockets.sync.client import connect

from integration.procs import HIL, MARGIN_S, Process, read_journal

PERIOD_NS = 10_000_000
"""The shipped profile's cycle (10 ms): the slot clock of the recording."""
KINDS = ("state", "stats", "event", "summary", "journal")


def run_virtual(out: Path) -> None:
    r = subprocess.run([*HIL, "run", "--virtual", "--no-plots", "--quiet", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def messages(path: Path) -> tuple[dict, list[tuple[str, dict, bytes, int]]]:
    """The channels' topics with their schema records, and every message (topic, decoded,
    raw, log time) in file order."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, f"{path} has no summary section (not closed?)"
        channels = {c.topic: summary.schemas.get(c.schema_id)
                    for c in summary.channels.values()}
        found = [(channel.topic, json.loads(m.data), bytes(m.data), m.log_time)
                 for _, channel, m in reader.iter_messages(log_time_order=False)]
    return channels, found


def test_a_virtual_run_leaves_a_recording_every_message_valid(tmp_path):
    run_virtual(tmp_path)
    channels, found = messages(tmp_path / "run.mcap")
    assert set(channels) == {f"hil/gantry1/{k}" for k in KINDS}
    for topic, schema in channels.items():
        assert schema is not None and schema.encoding == "jsonschema", topic
        assert json.loads(schema.data)["required"], topic
    validators = {t: jsonschema.Draft202012Validator(json.loads(s.data))
                  for t, s in channels.items()}
    for topic, message, _, _ in found:
        validators[topic].validate(message)
    counts = Counter(topic for topic, *_ in found)
    assert all(counts[f"hil/gantry1/{k}"] > 0 for k in KINDS), counts
    assert counts["hil/gantry1/summary"] == 1

    header, records = read_journal(tmp_path / "journal.jsonl")
    lines = (tmp_path / "journal.jsonl").read_bytes().splitlines()[1:-1]  # no header, no end
    journal = [(raw, t) for topic, _, raw, t in found if topic == "hil/gantry1/journal"]
    assert len(journal) == len(records) == len(lines)
    assert [raw for raw, _ in journal] == lines  # each record as the journal has it
    assert [t for _, t in journal] == [header["started_ns"] + r["slot"] * PERIOD_NS
                                       for r in records]
    summary = next(m for topic, m, _, _ in found if topic == "hil/gantry1/summary")
    assert summary == {**json.loads((tmp_path / "summary.json").read_text()),
                       "seq": 0}
    phases = {m["phase"] for topic, m, _, _ in found if topic == "hil/gantry1/state"}
    assert {"DEMO_X", "DEMO_Y", "IMITATE"} <= phases


def test_export_writes_the_journal_as_the_live_recording_has_it(tmp_path):
    run_virtual(tmp_path / "run")
    _, live = messages(tmp_path / "run" / "run.mcap")
    r = subprocess.run([*HIL, "export", str(tmp_path / "run" / "journal.jsonl"), "--mcap",
                        str(tmp_path / "exported.mcap")], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    channels, exported = messages(tmp_path / "exported.mcap")
    assert channels["hil/gantry1/journal"].encoding == "jsonschema"
    assert ([(raw, t) for _, _, raw, t in exported]
            == [(raw, t) for topic, _, raw, t in live if topic == "hil/gantry1/journal"])
    assert f"exported {len(exported)} records" in r.stdout


def test_export_of_a_cut_and_of_a_damaged_journal_keeps_what_was_good(tmp_path):
    run_virtual(tmp_path / "run")
    lines = (tmp_path / "run" / "journal.jsonl").read_bytes().splitlines(keepends=True)
    cut = tmp_path / "cut.jsonl"
    cut.write_bytes(b"".join(lines[:101]) + lines[101][:40])  # header, 100 records, a piece
    r = subprocess.run([*HIL, "export", str(cut), "--mcap", str(tmp_path / "cut.mcap")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "inside line 102" in r.stdout and "Traceback" not in r.stderr
    assert len(messages(tmp_path / "cut.mcap")[1]) == 100

    damaged = tmp_path / "damaged.jsonl"
    bad = bytearray(lines[51])
    bad[30] ^= 0x01
    damaged.write_bytes(b"".join(lines[:51]) + bytes(bad) + b"".join(lines[52:]))
    r = subprocess.run([*HIL, "export", str(damaged), "--mcap", str(tmp_path / "bad.mcap")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "line 52" in r.stdout and "checksum" in r.stdout and "Traceback" not in r.stderr
    assert len(messages(tmp_path / "bad.mcap")[1]) == 50


def test_the_live_foxglove_view_advertises_and_streams_the_state(tmp_path, procs):
    bridge = Process(["run", "--set", 'station.device="sim-rt"', "--no-plots", "--out",
                      str(tmp_path), "--timeout", "60", "--foxglove", "127.0.0.1:0"], "bridge")
    procs.append(bridge)
    url = bridge.wait_for(r"foxglove: (ws://127\.0\.0\.1:\d+)", 60).group(1)
    with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        advertised: dict[str, dict] = {}
        for _ in range(20):
            message = ws.recv(timeout=10)
            if isinstance(message, str) and json.loads(message)["op"] == "advertise":
                advertised.update({c["topic"]: c for c in json.loads(message)["channels"]})
            if "hil/gantry1/state" in advertised:
                break
        state = advertised["hil/gantry1/state"]
        assert state["encoding"] == "json" and state["schemaEncoding"] == "jsonschema"
        validator = jsonschema.Draft202012Validator(json.loads(state["schema"]))
        ws.send(json.dumps({"op": "subscribe",
                            "subscriptions": [{"id": 7, "channelId": state["id"]}]}))
        slots: list[int] = []
        epochs: set[int] = set()
        for _ in range(200):
            frame = ws.recv(timeout=10)
            if not isinstance(frame, bytes):
                continue
            opcode, subscription, log_time = struct.unpack_from("<BIQ", frame)
            assert (opcode, subscription) == (1, 7)  # a message data frame, our subscription
            sample = json.loads(frame[13:])
            validator.validate(sample)
            slots.append(sample["slot"])
            epochs.add(log_time - sample["slot"] * PERIOD_NS)  # the slot clock: one start
            if len(slots) == 10:
                break
    assert len(slots) == 10 and slots == sorted(slots) and len(set(slots)) == 10
    assert len(epochs) == 1
    bridge.popen.send_signal(2)
    assert bridge.popen.wait(MARGIN_S) == 130
