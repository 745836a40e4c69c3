"""The station over CAN: transducer, IO and valve-terminal nodes, frames laid out in a DBC file.

Any python-can interface the profile names (socketcan on vcan0 or can0, socketcand, slcan,
virtual, vendor adapters). Receive filters pass the station's two id ranges (0x180-0x1FF from
the sensor nodes, 0x280-0x2FF from the valve terminal): in the kernel where the interface has
filters (socketcan), in python-can otherwise. ``read`` drains what arrived without blocking and
checks every frame's length and rolling counter and decodes it with cantools (a frame equal to
the last one of its message is not decoded again); ``write`` sends the valve command and the
heartbeat.

What the driver reports as a device fault (the image comes back with ``ok`` False, so the
program holds the valves safe; see ``hil.lfd`` for when a fault stops the process):
- a malformed frame: wrong length, an id in the station's ranges that the DBC does not define,
  a signal outside its DBC range (the last good values are kept);
- a silent node: no frame of a message for longer than its staleness limit;
- the valve terminal reporting that it timed out (its outputs are in the safe state);
- error frames (bus-off latches until frames flow again) and a bus that fails or disappears
  (reopened with capped exponential backoff).

The process image keeps its canonical analog format: a transducer position becomes the S7 word
(27648 = the axis length), a wire break 32767 and a sensor fault an invalid word, so the program
treats both fieldbuses alike.
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path
from typing import Any

import can
from hil_devices.can_frames import DbcError, decode, load_dbc
from hil_devices.plugins import CanConfig

from hil.contract import INPUT_BITS, MAGNET, OUTPUT_BITS
from hil.device import Device, DeviceConfigurationError, DeviceOperationError
from hil.image import InputImage, OutputImage
from hil.s7_analog import S7_NOMINAL, S7_OVERFLOW, S7_OVERSHOOT_MAX, to_word

# python-can's socketcand client logs a warning each time a TCP read ends inside a message,
# which is normal on a stream; at that rate the logging costs more than the frames.
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

STATION_RANGES = ((0x180, 0x780), (0x280, 0x780))
"""(id, mask) of the frames the bridge listens to: 0x180-0x1FF and 0x280-0x2FF."""
MAX_FRAMES_PER_CYCLE = 256
INVALID_WORD = 32512
CAN_ERR_BUSOFF = 0x40
CAN_ERR_CRTL = 0x04
TRANSDUCERS = {"X_TRANSDUCER": "x", "Y_TRANSDUCER": "y"}
NODE_NAMES = {"X_TRANSDUCER": "x transducer", "Y_TRANSDUCER": "y transducer",
              "STATION_INPUTS": "IO node", "WORKPIECE": "workpiece sensor",
              "VALVE_FEEDBACK": "valve terminal"}


ERROR_CLASSES_FILTER = {"can_id": 0, "can_mask": 0x1FFFFE00, "extended": True}
"""Where python-can filters in software (socketcand, virtual) error frames arrive as extended
frames whose id holds the error classes (0x001-0x1FF); this lets them through. SocketCAN
delivers error frames past the kernel filters anyway."""


def bus_filters() -> list[dict[str, Any]]:
    return [{"can_id": i, "can_mask": m, "extended": False} for i, m in STATION_RANGES] + [
        ERROR_CLASSES_FILTER]


def open_bus(config: CanConfig, filters: list[dict[str, Any]] | None = None) -> can.BusABC:
    """A python-can bus as the profile describes it (raises can.CanError or OSError)."""
    kwargs: dict[str, Any] = dict(config.options)
    if config.interface == "socketcand":
        kwargs.update(host=config.host, port=config.port, tcp_tune=True)
    elif config.interface not in ("socketcan", "virtual"):
        kwargs.setdefault("bitrate", config.bitrate)
    return can.Bus(interface=config.interface, channel=config.channel, can_filters=filters,
                   **kwargs)


def describe_error_frame(msg: can.Message) -> str:
    """Name an error frame by the classes in its id (linux/can/error.h)."""
    classes = {0x01: "TX timeout", 0x02: "lost arbitration", 0x04: "controller problem",
               0x08: "protocol violation", 0x10: "transceiver status", 0x20: "no ACK",
               0x40: "bus-off", 0x80: "bus error", 0x100: "controller restarted"}
    found = [name for bit, name in classes.items() if msg.arbitration_id & bit]
    return "CAN error frame: " + (", ".join(found) if found else f"id 0x{msg.arbitration_id:X}")


class CanDevice(Device):
    def __init__(self, config: CanConfig, dbc: Path, lengths: dict[str, float]) -> None:
        super().__init__()
        self.config = config
        self.dbc = dbc
        self.lengths = lengths
        self.bus: can.BusABC | None = None
        self.fault: str | None = None
        self.frames = 0
        self.lost_frames = 0
        self.malformed = 0
        self.error_frames = 0
        self.reopens = 0
        self.bus_off = False
        self.values: dict[str, dict[str, float]] = {}
        self.backoff = config.backoff()
        self._tx_counter = 0

    def _on_configure(self) -> None:
        try:
            self.db = load_dbc(self.dbc)
        except DbcError as exc:
            raise DeviceConfigurationError(str(exc)) from None
        try:
            self.rx = {self.db.get_message_by_name(n).frame_id: self.db.get_message_by_name(n)
                       for n in NODE_NAMES}
            self.command = self.db.get_message_by_name("VALVE_COMMAND")
            self.heartbeat = self.db.get_message_by_name("BRIDGE_HEARTBEAT")
        except KeyError as exc:
            raise DeviceConfigurationError(f"{self.dbc}: no message {exc}") from None
        self.status = self._status_values()
        self.limits = {m.name: (self.config.feedback_stale_s
                                if m.name in ("VALVE_FEEDBACK", "WORKPIECE")
                                else self.config.stale_s) for m in self.rx.values()}
        self.counters: dict[str, int] = {}
        self.by_name = {m.name: m for m in self.rx.values()}
        self._decoded: dict[str, bytearray] = {}
        self._changed = True
        self._last_image: InputImage | None = None
        self._rx_plan: dict[int, tuple[str, int, tuple[int, int] | None]] = {}
        for m in self.rx.values():
            counter = None
            for signal in m.signals:  # rolling counters: little-endian, unsigned, unscaled
                if signal.name == "counter" and signal.byte_order == "little_endian":
                    counter = (signal.start, (1 << signal.length) - 1)
            self._rx_plan[m.frame_id] = (m.name, m.length, counter)

    def _status_values(self) -> dict[str, int]:
        """The transducers' status numbers by name, from the DBC's ``VAL_`` table."""
        signal = self.db.get_message_by_name("X_TRANSDUCER").get_signal_by_name("status")
        values = {str(name): int(number) for number, name in (signal.choices or {}).items()}
        for needed in ("wire break", "sensor fault"):
            if needed not in values:
                raise DeviceConfigurationError(f"{self.dbc}: X_TRANSDUCER status has no value "
                                               f"{needed!r} (VAL_ table)")
        return values

    def _on_activate(self) -> None:
        self._open(time.monotonic())

    def _open(self, now: float) -> bool:
        try:
            self.bus = open_bus(self.config, bus_filters())
        except (can.CanError, OSError, ValueError) as exc:
            self._lost(f"cannot open the {self.config.interface} bus "
                       f"{self.config.channel}: {exc}", now)
            return False
        self.reopens += 1
        self.seen = dict.fromkeys(self.limits, now)  # each node gets its limit from now
        return True

    def _lost(self, message: str, now: float) -> None:
        if self.bus is not None:
            with contextlib.suppress(can.CanError, OSError):
                self.bus.shutdown()
        self.bus = None
        self.fault = message
        self.backoff.failed(now)

    def _write_safe(self, outputs: OutputImage) -> None:
        """The safe command; a magnet never commanded keeps what the valve terminal reported
        (with no report either, nothing is sent: the terminal is in its own safe state)."""
        bits = dict(outputs.bits)
        if MAGNET not in bits:
            driven = self.values.get("VALVE_FEEDBACK", {})
            if MAGNET not in driven:
                return
            bits[MAGNET] = bool(driven[MAGNET])
        if self.bus is None:
            raise DeviceOperationError("safe state not sent: the bus is closed")
        try:
            self._send_outputs(bits, outputs.data)
        except (can.CanError, OSError) as exc:
            raise DeviceOperationError(f"safe state not sent: {exc}") from None

    def _on_shutdown(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    # --- receive --------------------------------------------------------------------------

    def _read(self) -> InputImage:
        now = time.monotonic()
        if self.bus is None and (not self.backoff.due(now) or not self._open(now)):
            return self._image([f"{self.fault} (reopen in "
                                f"{self.backoff.wait_s(now) * 1000:.0f} ms)"])
        problems: list[str] = []
        assert self.bus is not None
        try:
            for _ in range(MAX_FRAMES_PER_CYCLE):
                msg = self.bus.recv(timeout=0)
                if msg is None:
                    break
                problem = self._take(msg, now)
                if problem is not None:
                    problems.append(problem)
        except (can.CanError, OSError) as exc:
            self._lost(f"{self.config.interface} bus {self.config.channel} failed: {exc}", now)
            return self._image([str(self.fault)])
        for name, limit in self.limits.items():
            age = now - self.seen[name]
            if age > limit:
                problems.append(f"{NODE_NAMES[name]} silent for {age * 1000:.0f} ms "
                                f"(limit {limit * 1000:g} ms)")
        if self.values.get("VALVE_FEEDBACK", {}).get("timed_out"):
            problems.append("valve terminal timed out: its outputs are in the safe state")
        if self.bus_off:
            problems.append("CAN bus-off")
        self.fault = problems[0] if problems else None
        if not problems:
            self.backoff.succeeded()
        return self._image(problems)

    def _take(self, msg: can.Message, now: float) -> str | None:
        """Check one frame and take its values (the per-frame hot path: no formatting unless
        something is wrong)."""
        if msg.is_error_frame:
            self.error_frames += 1
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self.bus_off = True
            return describe_error_frame(msg)
        self.bus_off = False
        rx = None if msg.is_extended_id else self._rx_plan.get(msg.arbitration_id)
        data = msg.data
        if rx is None:
            self.malformed += 1
            return (f"frame 0x{msg.arbitration_id:03X}: unknown id ({len(data)} bytes "
                    f"{bytes(data).hex(' ')}) in the station's range")
        name, length, counter = rx
        if len(data) != length:
            self.malformed += 1
            return (f"frame 0x{msg.arbitration_id:03X} {name}: {len(data)} bytes, "
                    f"expected {length}")
        if counter is not None:
            start, mask = counter
            value = int.from_bytes(data, "little") >> start & mask
            last = self.counters.get(name)
            if last is not None:
                self.lost_frames += (value - last - 1) & mask
            self.counters[name] = value
        problem = self._decode(name, data)
        if problem is not None:
            return problem
        self.seen[name] = now
        self.frames += 1
        return None

    def _decode(self, name: str, data: bytearray) -> str | None:
        """Decode a frame and check every signal against its range (a frame equal to the last
        one decoded of its message is already known good)."""
        if data == self._decoded.get(name):
            return None
        m = self.by_name[name]
        values = decode(m, bytes(data))
        for signal in m.signals:
            v = values[signal.name]
            low, high = signal.minimum, signal.maximum
            if (low is not None and v < low) or (high is not None and v > high):
                self.malformed += 1
                self._decoded.pop(name, None)
                return (f"frame 0x{m.frame_id:03X} {m.name}: {signal.name} {v:g} outside "
                        f"[{low:g}, {high:g}]")
        self.values[name] = values
        self._decoded[name] = data
        self._changed = True
        return None

    def _image(self, problems: list[str]) -> InputImage:
        """The process image from the newest values; unchanged values give the same image."""
        last = self._last_image
        if not problems and not self._changed and last is not None and last.ok:
            return last
        self._changed = False
        v = self.values
        words = {}
        for name, axis in TRANSDUCERS.items():
            t = v.get(name)
            if t is None:
                words[f"{axis}_position"] = INVALID_WORD
            elif t["status"] == self.status["wire break"]:
                words[f"{axis}_position"] = S7_OVERFLOW
            elif t["status"] == self.status["sensor fault"]:
                words[f"{axis}_position"] = INVALID_WORD
            else:
                raw = round(t["position"] / self.lengths[axis] * S7_NOMINAL)
                words[f"{axis}_position"] = to_word(raw if raw <= S7_OVERSHOOT_MAX
                                                    else S7_OVERFLOW)
        inputs = v.get("STATION_INPUTS", {})
        bits = {name: bool(inputs.get(name, 0)) for name in INPUT_BITS}
        w = v.get("WORKPIECE", {})
        fb = v.get("VALVE_FEEDBACK", {})
        data = {"workpiece_x": to_word(round(w.get("workpiece_x", 0.0) * 10)),
                "workpiece_y": to_word(round(w.get("workpiece_y", 0.0) * 10)),
                "workpiece_held": int(w.get("workpiece_held", 0)),
                "valve_timed_out": int(fb.get("timed_out", 0))}
        fault = "; ".join(problems[:3]) + (f" (+{len(problems) - 3} more)"
                                           if len(problems) > 3 else "")
        self._last_image = InputImage(bits, words, data, ok=not problems, fault=fault or None)
        return self._last_image

    # --- send -----------------------------------------------------------------------------

    def _write(self, outputs: OutputImage) -> None:
        if self.bus is None:
            return
        try:
            self._send_outputs(outputs.bits, outputs.data)
        except (can.CanError, OSError) as exc:
            self._lost(f"{self.config.interface} bus {self.config.channel}: send failed: {exc}",
                       time.monotonic())

    def _send_outputs(self, bits: dict[str, bool], data: dict[str, int]) -> None:
        assert self.bus is not None
        self._tx_counter = (self._tx_counter + 1) % 16
        command = {name: int(bool(bits.get(name, False))) for name in OUTPUT_BITS}
        command["counter"] = self._tx_counter
        self.bus.send(can.Message(arbitration_id=self.command.frame_id, is_extended_id=False,
                                  data=self.command.encode(command)), timeout=0.002)
        beat = {"heartbeat": data.get("heartbeat", 0) & 0xFFFF,
                "lfd_phase": data.get("lfd_phase", 0)}
        self.bus.send(can.Message(arbitration_id=self.heartbeat.frame_id, is_extended_id=False,
                                  data=self.heartbeat.encode(beat)), timeout=0.002)
