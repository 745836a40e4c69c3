"""The S7-1500 IO image over Modbus/TCP (MB_SERVER), as the bridge's device.

Per cycle, one request per area: ``read`` does FC 2 (input bits), FC 4 (analog words) and FC 3
(the data block); ``write`` does FC 16 (heartbeat and phase) and FC 15 (output bits), heartbeat
first so that a PLC watchdog that tripped is cleared before the valves are commanded. The
address spans come from the profile's map, contiguous from the lowest to the highest address.

What a misbehaving PLC gets (faults never raise out of ``read``/``write``: the image comes back
with ``ok`` False and the fault named; whether it stops the process is the program's decision):

- no reply: a request waits for its reply the whole I/O budget (a reply late from a busy host is
  still a reply); a timeout keeps the connection, and pipelined, the reads that timed out are
  awaited again in the next cycle instead of being asked anew (their reply, when it comes, is as
  fresh as the PLC's answer; unpipelined, a late reply is skipped by its transaction id); only
  a PLC silent for ``give_up_s`` (``hil.station.connected.GIVE_UP_S``, and at least
  ``MAX_TIMEOUTS`` timeouts in a row) has its connection closed and a new one tried;
- a lost connection or an unusable reply: closed, and a new connection is tried once the backoff
  delay has passed (doubling from ``reconnect_delay_ms`` up to ``reconnect_delay_max_ms``); the
  delay starts again from the first only after a whole good read, so a server that accepts and
  then answers garbage, or hangs up after every reply, is not hammered;
- exception replies: 6 (busy) is asked again while the call's I/O budget lasts; 2 (illegal data
  address) and 3 (illegal data value) on the first connection are a profile error naming the
  area and the address (the map does not fit this PLC); every other code, and 2 or 3 later, is
  a device fault.

Each connection is checked before use: every read area once, and the coil span by FC 1; a
check that times out keeps the connection, unchecked and unwritten, and is asked again the next
cycle (``hil.station.connected``).

With ``modbus.pipeline = true`` the three reads go out in one TCP segment and their replies are
taken in order, and so do the writes, whose replies are taken with the next cycle's reads (an
exception reply to a write is named one cycle later): one round trip a cycle instead of five,
and a request may wait the whole I/O budget. Modbus/TCP
allows several transactions in flight; whether a PLC's server takes them is the PLC's (the
shipped emulator does; a real MB_SERVER should be tried with ``hil bench`` first), so it is off
unless the profile says so.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from hil_devices.modbus.client import (
    BUSY,
    ModbusExceptionResponse,
    ModbusTcpClient,
    Pending,
    decode_bits,
    decode_registers,
    read_request,
    write_coils_request,
    write_registers_request,
)
from hil_devices.modbus.config import IoMap, ModbusConfig
from hil_devices.siemens import analog as s7_analog

from hil.station.connected import ConnectedDevice
from hil.station.contract import BRIDGE_WORDS, WORKPIECE_WORDS
from hil.station.device import (
    ConnectionLost,
    DeviceConfigurationError,
    DeviceOperationError,
    DeviceTimeoutError,
)
from hil.station.image import InputImage, OutputImage

MAX_IN_FLIGHT = 16
"""Pipelined requests awaiting replies, at most: while a PLC does not answer, the writes beyond
it are held back (counted), so it does not come back to a backlog of stale commands."""
MAP_ERRORS = (2, 3)
"""Exception codes that mean the address map does not fit the PLC."""
BUSY_PAUSE_S = 0.0005
T = TypeVar("T")
Reply = tuple[list[bool], list[int], list[int]]


@dataclass(frozen=True)
class Span:
    """A contiguous address range of one area and the names at each address."""

    area: str
    start: int
    count: int
    names: dict[str, int]
    """Signal name -> offset in the span."""

    @classmethod
    def of(cls, area_name: str, area: dict[str, int],
           names: tuple[str, ...] | None = None) -> Span:
        chosen = {n: a for n, a in area.items() if names is None or n in names}
        start = min(chosen.values())
        return cls(area_name, start, max(chosen.values()) - start + 1,
                   {n: a - start for n, a in chosen.items()})

    def runs(self, names: set[str]) -> list[tuple[int, list[str]]]:
        """Contiguous address runs covering ``names``: (start address, the name at each)."""
        by_offset = sorted((self.names[n], n) for n in names)
        runs: list[tuple[int, list[str]]] = []
        for offset, name in by_offset:
            if runs and runs[-1][0] + len(runs[-1][1]) == self.start + offset:
                runs[-1][1].append(name)
            else:
                runs.append((self.start + offset, [name]))
        return runs


class MapMismatch(DeviceOperationError):
    """The PLC refuses an area of the profile's address map (exception 2 or 3)."""

    def __init__(self, span: Span, exc: ModbusExceptionResponse, where: str) -> None:
        self.code = exc.code
        super().__init__(f"io.{span.area} (addresses {span.start}..{span.start + span.count - 1}"
                         f"): the PLC at {where} answers {exc}; the profile's map does not fit "
                         f"this PLC")


class S7ModbusDevice(ConnectedDevice[Reply]):
    refusals = (MapMismatch,)

    def __init__(self, config: ModbusConfig, io: IoMap, axes: Mapping[str, float],
                 period_s: float, give_up_s: float = 0.0) -> None:
        """``axes``: each axis's length (the analog word's 27648). ``give_up_s``: how long a
        connected PLC may stay silent before its connection is closed (at least
        ``hil.station.connected.MAX_TIMEOUTS`` timeouts in a row)."""
        self.config = config
        self.io = io
        self.axes = dict(axes)
        self.budget_s = config.io_budget_s(period_s)
        self.timeout_s = config.timeout_s(period_s)
        self.client = ModbusTcpClient(config.host, config.port, config.unit_id, self.timeout_s)
        super().__init__(self.client, config.backoff(), give_up_s)
        self.busy_retries = 0
        self.late_reads = 0
        """Pipelined reads whose replies were taken a cycle (or more) after they were sent."""
        self.writes_held = 0
        """Pipelined writes not sent because ``MAX_IN_FLIGHT`` requests awaited replies."""
        self._lengths = {f"{axis}_position": length for axis, length in self.axes.items()}
        self._budget_end = 0.0
        self.awaited: list[Pending] = []
        """Pipelined requests sent whose replies are still to be taken, in the order sent."""
        self.reads_awaited: list[Pending] | None = None
        """The pipelined reads among them whose replies will be the next image."""

    def _on_configure(self) -> None:
        if self.config.port == 0:
            raise DeviceConfigurationError("modbus.port is 0: no server to connect to")
        self.di = Span.of("discrete_inputs", self.io.discrete_inputs)
        self.ir = Span.of("input_registers", self.io.input_registers)
        self.hr = Span.of("holding_registers", self.io.holding_registers)
        self.coils = Span.of("coils", self.io.coils)
        self.hr_out = Span.of("holding_registers", self.io.holding_registers, BRIDGE_WORDS)
        self.reads = ((self.di, 2), (self.ir, 4), (self.hr, 3))
        self.read_batch = [(read_request(f, span.start, span.count),
                            f"FC{f} address {span.start} count {span.count}")
                           for span, f in self.reads]
        if self.hr_out.count != len(BRIDGE_WORDS):
            raise DeviceConfigurationError(
                f"holding registers {', '.join(BRIDGE_WORDS)} must be adjacent, they are at "
                f"{[self.io.holding_registers[n] for n in BRIDGE_WORDS]}")

    # --- connection -------------------------------------------------------------------

    def _forget(self) -> None:
        self.awaited = []
        self.reads_awaited = None

    def _probe(self) -> None:
        """One read of every area the cycle uses (coils by FC 1), so a map that does not fit
        fails here, named, and not in the middle of a cycle."""
        for span, function in (*self.reads, (self.coils, 1)):
            try:
                self._read_span(span, function)
            except ModbusExceptionResponse as exc:
                if exc.code in MAP_ERRORS:
                    raise MapMismatch(span, exc, self.where) from None
                # any other exception reply is an answer: the connection works, and the
                # cycle's reads will name the fault

    def _read_span(self, span: Span, function: int) -> list[bool] | list[int]:
        if function in (1, 2):
            return self._read_bits(span, function)
        return self._read_registers(span, function)

    def _read_bits(self, span: Span, function: int = 2) -> list[bool]:
        return self._call(self.client.read_bits, function, span.start, span.count)

    def _read_registers(self, span: Span, function: int) -> list[int]:
        return self._call(self.client.read_registers, function, span.start, span.count)

    def _answered(self, exc: DeviceOperationError) -> bool:
        return isinstance(exc, ModbusExceptionResponse)  # a proper reply: the connection is fine

    def _call(self, request: Callable[..., T], *args: Any) -> T:
        """Run one request, asking again while the PLC answers busy and the budget of this
        read or write (half the cycle's ``io_budget_ms``) lasts."""
        deadline = self._budget_end
        while True:
            try:
                return request(*args)
            except ModbusExceptionResponse as exc:
                if (exc.code != BUSY
                        or time.monotonic() + BUSY_PAUSE_S + self.timeout_s > deadline):
                    raise
                self.busy_retries += 1
                time.sleep(BUSY_PAUSE_S)

    # --- the cycle --------------------------------------------------------------------

    def _cycle_start(self) -> float:
        """Now, and the end of this read's or write's budget (half of ``io_budget_ms``)."""
        now = time.monotonic()
        self._budget_end = now + self.budget_s / 2
        return now

    def _read_reply(self) -> Reply:
        if self.config.pipeline:
            return self._read_pipelined()
        return (self._read_bits(self.di), self._read_registers(self.ir, 4),
                self._read_registers(self.hr, 3))

    def _took(self, reply: Reply) -> InputImage:
        """The registers read, in engineering units: the analog words as readings in mm, the
        test bench's workpiece words (INT, 0.1 mm) as a position."""
        bits, words, data = reply
        block = {n: data[o] for n, o in self.hr.names.items()}
        analog = {n: words[o] for n, o in self.ir.names.items()}
        workpiece = None
        if "workpiece_x" in block and "workpiece_y" in block:
            workpiece = (s7_analog.to_signed(block["workpiece_x"]) / 10,
                         s7_analog.to_signed(block["workpiece_y"]) / 10)
        held = block.get("workpiece_held")
        return InputImage(
            bits={n: bits[o] for n, o in self.di.names.items()},
            positions={n.removesuffix("_position"): s7_analog.decode(w, self._lengths[n])
                       for n, w in analog.items() if n in self._lengths},
            data={n: v for n, v in (*block.items(), *analog.items())
                  if n not in WORKPIECE_WORDS and n not in self._lengths},
            workpiece_mm=workpiece, workpiece_held=None if held is None else bool(held))

    def _read_pipelined(self) -> Reply:
        """The three reads in one segment, one round trip (``modbus.pipeline``); the replies
        to the last cycle's writes come first on the stream and are taken with them. Reads
        still awaited from a cycle that timed out are not asked again: their replies are
        taken now (the PLC answers in order, so asking again would only queue behind them),
        and writes sent after them are left for later."""
        batch = self.read_batch
        if self.reads_awaited is None:
            self.reads_awaited = self.client.send(batch)
            self.awaited += self.reads_awaited
        else:
            self.late_reads += 1
        # the reads were sent together: what came before them, and they, end with them
        through = self.awaited.index(self.reads_awaited[-1]) + 1
        awaited, self.awaited = self.awaited[:through], self.awaited[through:]
        try:
            replies = self.client.collect(awaited)[-len(batch):]
        except DeviceTimeoutError:
            self.awaited[:0] = awaited  # still coming: taken in the next cycle
            raise
        except ModbusExceptionResponse as exc:
            self.reads_awaited = None
            if exc.code != BUSY:
                raise
            replies = self._call(self.client.pipeline, batch)
        self.reads_awaited = None
        (di, _), (ir, _), (hr, _) = self.reads
        return (decode_bits(replies[0], di.count, batch[0][1]),
                decode_registers(replies[1], ir.count, batch[1][1]),
                decode_registers(replies[2], hr.count, batch[2][1]))

    def _write_outputs(self, outputs: OutputImage) -> None:
        self._cycle_start()
        self._send(outputs)

    def _send(self, outputs: OutputImage, wait: bool = False) -> None:
        """``wait``: pipelined too, take the replies now (else with the next read)."""
        data = [0] * self.hr_out.count
        for name, offset in self.hr_out.names.items():
            data[offset] = outputs.data.get(name, 0) & 0xFFFF
        # heartbeat first: a tripped PLC watchdog is cleared before the valves are commanded
        # (a trip clears the old commands: the coils written next are the ones that count;
        # pipelined, the server takes them in the order sent)
        runs = [(start, [bool(outputs.bits[n]) for n in names]) for start, names in
                self.coils.runs(set(outputs.bits) & set(self.coils.names))]
        if self.config.pipeline:
            batch = [(write_registers_request(self.hr_out.start, data),
                      f"FC16 address {self.hr_out.start} count {len(data)}")]
            batch += [(write_coils_request(start, values),
                       f"FC15 address {start} count {len(values)}") for start, values in runs]
            if not wait and len(self.awaited) + len(batch) > MAX_IN_FLIGHT:
                self.writes_held += 1
                return
            self.awaited += self.client.send(batch)
            if wait:
                awaited = self.awaited
                self._forget()
                self.client.collect(awaited)
            return
        self._call(self.client.write_registers, self.hr_out.start, data)
        for start, values in runs:
            self._call(self.client.write_coils, start, values)

    def _write_safe(self, outputs: OutputImage) -> None:
        """The safe state, over a fresh connection if the current one is gone (one attempt,
        bounded by the request timeout); raises if it cannot be written."""
        self._cycle_start()
        if not self.client.connected:
            try:
                self.client.connect()
            except DeviceOperationError as exc:
                raise ConnectionLost(f"safe state not written: {exc}") from None
        self._send(outputs, wait=True)
