"""The S7-1500 IO image over Modbus/TCP (MB_SERVER), as the bridge's device.

Per cycle, one request per area: ``read`` does FC 2 (input bits), FC 4 (analog words) and FC 3
(the data block); ``write`` does FC 16 (heartbeat and phase) and FC 15 (output bits), heartbeat
first so that a PLC watchdog that tripped is cleared before the valves are commanded. The
address spans come from the profile's map, contiguous from the lowest to the highest address.

Faults never raise out of ``read``/``write``: the image comes back with ``ok`` False and the
fault named. A timeout keeps the connection (the late reply is skipped by its transaction id)
until ``MAX_TIMEOUTS`` in a row; a lost connection or a malformed reply closes it, and a
reconnect is tried once the backoff delay has passed (doubling from ``reconnect_delay_ms`` up to
``reconnect_delay_max_ms``), each attempt bounded by the request timeout so the cycle keeps its
schedule. Whether a fault stops the process is the program's decision (``hil.lfd``).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

from devices.base import (
    Device,
    DeviceConfigurationError,
    DeviceOperationError,
    DeviceTimeoutError,
)
from devices.modbus_tcp import ModbusTcpClient
from hil.image import InputImage, OutputImage
from hil.profile import IoMap, ModbusConfig

BRIDGE_WRITES = ("heartbeat", "lfd_phase")
MAX_TIMEOUTS = 3


@dataclass(frozen=True)
class Span:
    """A contiguous address range of one area and the names at each address."""

    start: int
    count: int
    names: dict[str, int]
    """Signal name -> offset in the span."""

    @classmethod
    def of(cls, area: dict[str, int], names: tuple[str, ...] | None = None) -> Span:
        chosen = {n: a for n, a in area.items() if names is None or n in names}
        start = min(chosen.values())
        return cls(start, max(chosen.values()) - start + 1,
                   {n: a - start for n, a in chosen.items()})


class S7ModbusDevice(Device):
    def __init__(self, config: ModbusConfig, io: IoMap) -> None:
        super().__init__()
        self.config = config
        self.io = io
        self.client = ModbusTcpClient(config.host, config.port, config.unit_id,
                                      config.timeout_s)
        self.fault: str | None = None
        self.reconnects = 0
        self.failures = 0
        self.timeouts_in_a_row = 0
        self._retry_at = 0.0
        self._delay = config.reconnect_delay_s
        self._last = InputImage({}, {}, {}, ok=False, fault="not read yet")

    def _on_configure(self) -> None:
        if self.config.port == 0:
            raise DeviceConfigurationError("modbus.port is 0: no server to connect to")
        self.di = Span.of(self.io.discrete_inputs)
        self.ir = Span.of(self.io.input_registers)
        self.hr = Span.of(self.io.holding_registers)
        self.coils = Span.of(self.io.coils)
        self.hr_out = Span.of(self.io.holding_registers, BRIDGE_WRITES)
        if self.hr_out.count != len(BRIDGE_WRITES):
            raise DeviceConfigurationError(
                f"holding registers {', '.join(BRIDGE_WRITES)} must be adjacent, they are at "
                f"{[self.io.holding_registers[n] for n in BRIDGE_WRITES]}")

    def _on_activate(self) -> None:
        self._try_connect(time.monotonic())

    def _on_deactivate(self) -> None:
        if self.client.connected:
            with contextlib.suppress(DeviceOperationError):
                self.client.write_coils(self.coils.start, [False] * self.coils.count)
        self.client.close()

    def _on_shutdown(self) -> None:
        self.client.close()

    def _try_connect(self, now: float) -> bool:
        try:
            self.client.connect()
        except DeviceOperationError as exc:
            self._fail(exc, now)
            return False
        self.reconnects += 1
        self._delay = self.config.reconnect_delay_s
        self.fault = None
        return True

    def _fail(self, exc: DeviceOperationError, now: float) -> None:
        message = str(exc)
        self.failures += 1
        if isinstance(exc, DeviceTimeoutError):
            self.timeouts_in_a_row += 1
            if self.timeouts_in_a_row < MAX_TIMEOUTS:
                self.fault = message
                self._retry_at = now
                return
        self.timeouts_in_a_row = 0
        self.fault = message
        self._retry_at = now + self._delay
        self._delay = min(self._delay * 2, self.config.reconnect_delay_max_s)

    def _read(self) -> InputImage:
        now = time.monotonic()
        if not self.client.connected and (now < self._retry_at or not self._try_connect(now)):
            return self._faulted()
        c = self.client
        try:
            bits = c.read_bits(2, self.di.start, self.di.count)
            words = c.read_registers(4, self.ir.start, self.ir.count)
            data = c.read_registers(3, self.hr.start, self.hr.count)
        except DeviceOperationError as exc:
            self._fail(exc, now)
            return self._faulted()
        self.timeouts_in_a_row = 0
        self._last = InputImage(
            bits={n: bits[o] for n, o in self.di.names.items()},
            words={n: words[o] for n, o in self.ir.names.items()},
            data={n: data[o] for n, o in self.hr.names.items()},
        )
        return self._last

    def _faulted(self) -> InputImage:
        last = self._last
        if self.client.connected:
            fault = str(self.fault)
        else:
            retry_ms = max(0.0, (self._retry_at - time.monotonic()) * 1000)
            fault = f"{self.fault} (reconnect in {retry_ms:.0f} ms)"
        return InputImage(last.bits, last.words, last.data, ok=False, fault=fault)

    def _write(self, outputs: OutputImage) -> None:
        if not self.client.connected:
            return
        data = [0] * self.hr_out.count
        for name, offset in self.hr_out.names.items():
            data[offset] = outputs.data.get(name, 0) & 0xFFFF
        bits = [False] * self.coils.count
        for name, offset in self.coils.names.items():
            bits[offset] = outputs.bits.get(name, False)
        try:  # heartbeat first: it clears a tripped PLC watchdog before the valves are set
            self.client.write_registers(self.hr_out.start, data)
            self.client.write_coils(self.coils.start, bits)
        except DeviceOperationError as exc:
            self._fail(exc, time.monotonic())
