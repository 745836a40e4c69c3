"""A lean synchronous Modbus/TCP client: one outstanding request, bounded waits, no threads.

Framing (MBAP): transaction id (2), protocol id 0 (2), length (2) = unit + PDU, unit id (1),
then the PDU. ``FrameReader`` reassembles replies from any split or joined TCP segments and
rejects malformed headers; the client drops stale replies (a transaction id from a request
that already timed out) and reads on until its own reply or the deadline.
"""

from __future__ import annotations

import select
import socket
import struct
import time
from dataclasses import dataclass

from devices.base import DeviceOperationError, DeviceTimeoutError

MBAP = struct.Struct(">HHHB")
MAX_ADU = 260
EXCEPTION_NAMES = {
    1: "illegal function", 2: "illegal data address", 3: "illegal data value",
    4: "server device failure", 5: "acknowledge", 6: "server device busy",
    10: "gateway path unavailable", 11: "gateway target device failed to respond",
}


class ModbusExceptionResponse(DeviceOperationError):
    def __init__(self, function: int, code: int, what: str) -> None:
        self.function, self.code = function, code
        name = EXCEPTION_NAMES.get(code, "unknown")
        super().__init__(f"{what}: exception {code} ({name})")


class MalformedFrame(DeviceOperationError):
    """Bytes that are not a Modbus/TCP reply."""


class ConnectionLost(DeviceOperationError):
    pass


@dataclass(frozen=True)
class Frame:
    transaction: int
    unit: int
    pdu: bytes


class FrameReader:
    """Reassembles MBAP frames from a byte stream."""

    def __init__(self) -> None:
        self.buffer = bytearray()

    def feed(self, data: bytes) -> list[Frame]:
        self.buffer += data
        frames = []
        while len(self.buffer) >= MBAP.size:
            tid, pid, length, unit = MBAP.unpack_from(self.buffer)
            if pid != 0:
                raise MalformedFrame(f"protocol id {pid} in reply header "
                                     f"{bytes(self.buffer[:7]).hex(' ')}")
            if not 2 <= length <= MAX_ADU - 6:
                raise MalformedFrame(f"length {length} in reply header "
                                     f"{bytes(self.buffer[:7]).hex(' ')}")
            end = 6 + length
            if len(self.buffer) < end:
                break
            frames.append(Frame(tid, unit, bytes(self.buffer[MBAP.size:end])))
            del self.buffer[:end]
        return frames


def encode_request(transaction: int, unit: int, pdu: bytes) -> bytes:
    return MBAP.pack(transaction, 0, len(pdu) + 1, unit) + pdu


def read_request(function: int, address: int, count: int) -> bytes:
    return struct.pack(">BHH", function, address, count)


def write_coils_request(address: int, values: list[bool]) -> bytes:
    packed = bytearray((len(values) + 7) // 8)
    for i, v in enumerate(values):
        if v:
            packed[i // 8] |= 1 << (i % 8)
    return struct.pack(">BHHB", 15, address, len(values), len(packed)) + bytes(packed)


def write_registers_request(address: int, values: list[int]) -> bytes:
    return struct.pack(f">BHHB{len(values)}H", 16, address, len(values), 2 * len(values),
                       *values)


def decode_bits(pdu: bytes, count: int, what: str) -> list[bool]:
    if len(pdu) < 2 or pdu[1] != len(pdu) - 2 or pdu[1] != (count + 7) // 8:
        raise MalformedFrame(f"{what}: reply of {len(pdu)} bytes {pdu[:8].hex(' ')} does not "
                             f"carry {count} bits")
    return [bool(pdu[2 + i // 8] >> (i % 8) & 1) for i in range(count)]


def decode_registers(pdu: bytes, count: int, what: str) -> list[int]:
    if len(pdu) != 2 + 2 * count or pdu[1] != 2 * count:
        raise MalformedFrame(f"{what}: reply of {len(pdu)} bytes {pdu[:8].hex(' ')} does not "
                             f"carry {count} registers")
    return list(struct.unpack_from(f">{count}H", pdu, 2))


class ModbusTcpClient:
    def __init__(self, host: str, port: int, unit: int, timeout_s: float) -> None:
        self.host, self.port, self.unit, self.timeout_s = host, port, unit, timeout_s
        self.sock: socket.socket | None = None
        self._tid = 0
        self._reader = FrameReader()
        self.stale_replies = 0

    @property
    def connected(self) -> bool:
        return self.sock is not None

    def connect(self, timeout_s: float | None = None) -> None:
        self.close()
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(timeout_s if timeout_s is not None else self.timeout_s)
        try:
            sock.connect((self.host, self.port))
        except OSError as exc:
            sock.close()
            if isinstance(exc, TimeoutError):
                raise DeviceTimeoutError(f"connect to {self.host}:{self.port} timed out") from None
            raise ConnectionLost(f"connect to {self.host}:{self.port}: "
                                 f"{exc.strerror or exc}") from None
        sock.setblocking(False)
        self.sock = sock
        self._reader = FrameReader()

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def request(self, pdu: bytes, what: str) -> bytes:
        """Send one request PDU and return the reply PDU; raises DeviceOperationError."""
        sock = self.sock
        if sock is None:
            raise ConnectionLost(f"{what}: not connected")
        self._tid = (self._tid + 1) & 0xFFFF
        tid = self._tid
        deadline = time.monotonic() + self.timeout_s
        try:
            sock.send(encode_request(tid, self.unit, pdu))
            while True:
                # a reply already waiting counts even if this process was descheduled
                # past the deadline: check the socket before declaring a timeout
                remaining = max(0.0, deadline - time.monotonic())
                readable, _, _ = select.select([sock], [], [], remaining)
                if not readable:
                    if time.monotonic() >= deadline:
                        raise DeviceTimeoutError(
                            f"{what}: no reply within {self.timeout_s * 1000:g} ms")
                    continue
                data = sock.recv(4096)
                if not data:
                    raise ConnectionLost(f"{what}: connection closed by the server")
                for frame in self._reader.feed(data):
                    if frame.transaction != tid:
                        self.stale_replies += 1
                        continue
                    return self._check(frame, pdu[0], what)
        except OSError as exc:
            self.close()
            raise ConnectionLost(f"{what}: {exc.strerror or exc}") from None
        except (ModbusExceptionResponse, DeviceTimeoutError):
            # a proper reply, or a late one that the next request will skip by its
            # transaction id: the connection stays
            raise
        except DeviceOperationError:
            self.close()  # garbage on the stream: it can no longer be trusted
            raise

    def _check(self, frame: Frame, function: int, what: str) -> bytes:
        pdu = frame.pdu
        if frame.unit != self.unit:
            raise MalformedFrame(f"{what}: reply from unit {frame.unit}, asked unit {self.unit}")
        if pdu[0] == function | 0x80:
            raise ModbusExceptionResponse(function, pdu[1] if len(pdu) > 1 else 0, what)
        if pdu[0] != function:
            raise MalformedFrame(f"{what}: reply with function {pdu[0]}, asked {function}")
        return pdu

    def read_bits(self, function: int, address: int, count: int) -> list[bool]:
        what = f"FC{function} address {address} count {count}"
        return decode_bits(self.request(read_request(function, address, count), what), count,
                           what)

    def read_registers(self, function: int, address: int, count: int) -> list[int]:
        what = f"FC{function} address {address} count {count}"
        return decode_registers(self.request(read_request(function, address, count), what),
                                count, what)

    def write_coils(self, address: int, values: list[bool]) -> None:
        self.request(write_coils_request(address, values),
                     f"FC15 address {address} count {len(values)}")

    def write_registers(self, address: int, values: list[int]) -> None:
        self.request(write_registers_request(address, values),
                     f"FC16 address {address} count {len(values)}")

