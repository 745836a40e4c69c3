"""``hil bench can``: the CAN driver's receive path against python-can's bare socketcand bus.

A hub and a sender process (the station's five frame types, round robin, at a fixed rate) run
on loopback. Three clients of the hub receive the same frames: the driver (``CanDevice.read``:
drain, decode, range checks, staleness, image), a bare python-can socketcand bus
(``recv(timeout=0)`` until empty), and a bare bus that also decodes every frame with cantools
(what a user would otherwise write: the baseline of the target). Every 10 ms cycle each drains
what arrived, timed, in every order of the three in turn (whoever reads first may find a frame
still arriving). Reported: frames per second each received, the per-cycle receive cost (median,
p99) and the ratios of the medians, at the station's own traffic and on a busy bus. Targets:
the driver, which checks more, at most 1.0x of the decoding client, and at most 1.5x of the
bare bus at 2000 frames/s. ``--json`` prints one object with ``rx_ratio_vs_decoding_350``,
``rx_ratio_vs_decoding_2000``, ``rx_ratio_vs_raw_350``, ``rx_ratio_vs_raw_2000`` and every
figure under ``loads``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import time
from typing import Any

import can
import numpy as np
from hil_devices.can_bus import CanDevice, bus_filters
from hil_devices.can_frames import load_dbc
from hil_devices.plugins import CanConfig

from hil import profile as profile_mod
from hil.children import LISTENING, Child

PERIOD_S = 0.010
RATES_HZ = (350, 2000)
"""The station's own traffic (the emulator's cyclic frames: about 350 a second), and a busy
bus of 2000 frames a second."""


def sender(port: int, rate_hz: float, duration_s: float) -> None:
    """Send the station's frames round robin at ``rate_hz`` (runs in its own process)."""
    config = profile_mod.load(profile_mod.PROFILE_DIR / "gantry-can-emulated.toml")
    db = load_dbc(config.file(config.section("can", CanConfig).dbc))
    names = ["X_TRANSDUCER", "Y_TRANSDUCER", "STATION_INPUTS", "WORKPIECE", "VALVE_FEEDBACK"]
    frames = []
    for k in range(16):
        for name in names:
            m = db.get_message_by_name(name)
            values: dict[str, float] = {s.name: 0 for s in m.signals}
            if "counter" in values:
                values["counter"] = k
            if "position" in values:
                values["position"] = 100.0 + k
            frames.append(can.Message(arbitration_id=m.frame_id, is_extended_id=False,
                                      data=m.encode(values)))
    bus = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
    start = time.perf_counter()
    n = 0
    while time.perf_counter() - start < duration_s:  # bounded by duration_s
        due = int((time.perf_counter() - start) * rate_hz)
        while n < due:
            bus.send(frames[n % len(frames)])
            n += 1
        time.sleep(0.0005)
    bus.shutdown()


def measure(quick: bool) -> dict[str, Any]:
    duration = 3.0 if quick else 8.0
    loads = {str(rate): measure_load(rate, duration) for rate in RATES_HZ}
    busy = loads[str(RATES_HZ[-1])]
    by_rate = {}
    for rate in RATES_HZ:
        figures = loads[str(rate)]
        by_rate[f"rx_ratio_vs_raw_{rate}"] = figures["rx_ratio_vs_raw"]
        by_rate[f"rx_ratio_vs_decoding_{rate}"] = figures["rx_ratio_vs_decoding"]
    return {**busy, **by_rate, "loads": loads}


def measure_load(rate_hz: float, duration: float) -> dict[str, Any]:
    hub = Child(["can-hub", "--port", "0"], LISTENING, "CAN hub")
    send = None
    try:
        port = hub.port()
        config = profile_mod.load(profile_mod.PROFILE_DIR / "gantry-can-emulated.toml",
                                  [f"can.port={port}", "can.stale_ms=1000",
                                   "can.feedback_stale_ms=1000"])
        can_config = config.section("can", CanConfig)
        device = CanDevice(can_config, config.file(can_config.dbc), config.axes)
        device.configure()
        device.activate()
        raw = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port,
                      tcp_tune=True, can_filters=bus_filters())  # the driver's filters too
        decoding = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port,
                           tcp_tune=True, can_filters=bus_filters())
        db = load_dbc(config.file(config.section("can", CanConfig).dbc))
        time.sleep(0.2)
        send = subprocess.Popen([sys.executable, "-m", "hil_tools.bench_can", "--send", str(port),
                                 str(rate_hz), str(duration + 1.0)])
        time.sleep(0.5)
        driver_t: list[float] = []
        raw_t: list[float] = []
        decode_t: list[float] = []
        raw_frames = 0
        frames_before = device.frames
        start = time.perf_counter()
        next_cycle = start
        def read_driver() -> None:
            t0 = time.perf_counter()
            device.read()
            driver_t.append(time.perf_counter() - t0)

        def read_raw() -> None:
            nonlocal raw_frames
            t0 = time.perf_counter()
            while raw.recv(timeout=0) is not None:
                raw_frames += 1
            raw_t.append(time.perf_counter() - t0)

        def read_decoding() -> None:
            t0 = time.perf_counter()
            for m in iter(lambda: decoding.recv(timeout=0), None):
                db.decode_message(m.arbitration_id, bytes(m.data), decode_choices=False)
            decode_t.append(time.perf_counter() - t0)

        # every order of the three in turn: whoever reads first may find a frame still
        # arriving, whoever reads last finds more of the cycle's frames complete
        orders = list(itertools.permutations((read_driver, read_raw, read_decoding)))
        cycle = 0
        while time.perf_counter() - start < duration:
            next_cycle += PERIOD_S
            for read in orders[cycle % len(orders)]:
                read()
            cycle += 1
            time.sleep(max(0.0, next_cycle - time.perf_counter()))
        elapsed = time.perf_counter() - start
        driver_frames = device.frames - frames_before
        raw.shutdown()
        decoding.shutdown()
        device.shutdown()
    finally:
        if send is not None:
            send.wait(30)
        hub.stop()
    d = np.asarray(driver_t) * 1e6
    r = np.asarray(raw_t) * 1e6
    c = np.asarray(decode_t) * 1e6
    return {
        "rate_hz": rate_hz,
        "driver_frames_per_s": driver_frames / elapsed,
        "raw_frames_per_s": raw_frames / elapsed,
        "driver_rx_p50_us": float(np.percentile(d, 50)),
        "driver_rx_p99_us": float(np.percentile(d, 99)),
        "raw_rx_p50_us": float(np.percentile(r, 50)),
        "raw_rx_p99_us": float(np.percentile(r, 99)),
        "rx_ratio_vs_raw": float(np.percentile(d, 50) / np.percentile(r, 50)),
        "raw_decode_rx_p50_us": float(np.percentile(c, 50)),
        "rx_ratio_vs_decoding": float(np.percentile(d, 50) / np.percentile(c, 50)),
        "frames_per_cycle": driver_frames / len(driver_t),
    }


def run(args: argparse.Namespace) -> int:
    result = measure(args.quick)
    if args.json:
        print(json.dumps(result, sort_keys=True))
        return 0
    for r in result["loads"].values():
        print(f"sender: {r['rate_hz']:g} frames/s through the hub, {r['frames_per_cycle']:.1f} "
              f"frames per 10 ms cycle")
        print(f"  driver (CanDevice.read)      {r['driver_frames_per_s']:7.0f} frames/s   "
              f"receive p50 {r['driver_rx_p50_us']:7.1f} us  p99 {r['driver_rx_p99_us']:7.1f} us")
        print(f"  bare python-can socketcand   {r['raw_frames_per_s']:7.0f} frames/s   "
              f"receive p50 {r['raw_rx_p50_us']:7.1f} us  p99 {r['raw_rx_p99_us']:7.1f} us")
        print(f"  bare bus + cantools decode of every frame       receive p50 "
              f"{r['raw_decode_rx_p50_us']:7.1f} us (driver / this: "
              f"{r['rx_ratio_vs_decoding']:.2f}, target <= 1.0: "
              f"{'met' if r['rx_ratio_vs_decoding'] <= 1.0 else 'MISSED'})")
        ok = r["rx_ratio_vs_raw"] <= 1.5
        print(f"  ratio {r['rx_ratio_vs_raw']:.2f} (target <= 1.5 at 2000 frames/s: "
              f"{'met' if ok else 'MISSED'}); "
              f"the driver's own work {r['driver_rx_p50_us'] - r['raw_rx_p50_us']:.0f} us "
              f"per cycle")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--send":
        sender(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]))
