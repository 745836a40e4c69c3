"""The Modbus/TCP client: framing checked against pymodbus's own framer, split, joined and
broken frames, and a fake server on loopback that misbehaves on purpose."""

import socket
import struct
import threading

import pytest
from pymodbus.framer import FramerSocket
from pymodbus.pdu import DecodePDU
from pymodbus.pdu.bit_message import ReadDiscreteInputsRequest, WriteMultipleCoilsRequest
from pymodbus.pdu.register_message import (
    ReadInputRegistersRequest,
    ReadInputRegistersResponse,
    WriteMultipleRegistersRequest,
)

from devices.base import DeviceTimeoutError
from devices.modbus_tcp import (
    FrameReader,
    MalformedFrame,
    ModbusExceptionResponse,
    ModbusTcpClient,
    decode_bits,
    decode_registers,
    encode_request,
    read_request,
    write_coils_request,
    write_registers_request,
)


def pymodbus_frame(pdu, tid=7, unit=1):
    pdu.transaction_id, pdu.dev_id = tid, unit
    return FramerSocket(DecodePDU(is_server=False)).buildFrame(pdu)


@pytest.mark.parametrize(
    ("ours", "theirs"),
    [
        (read_request(2, 0, 16), ReadDiscreteInputsRequest(address=0, count=16)),
        (read_request(4, 3, 2), ReadInputRegistersRequest(address=3, count=2)),
        (write_coils_request(0, [True, False, True, True, False, False, False, False, True]),
         WriteMultipleCoilsRequest(address=0, bits=[True, False, True, True, False, False,
                                                    False, False, True])),
        (write_registers_request(1, [0x1234, 7]),
         WriteMultipleRegistersRequest(address=1, registers=[0x1234, 7])),
    ],
)
def test_requests_match_pymodbus(ours, theirs):
    assert encode_request(7, 1, ours) == pymodbus_frame(theirs)


def test_reader_handles_split_and_joined_frames():
    reply = ReadInputRegistersResponse(registers=[1, 2, 65535])
    a = pymodbus_frame(reply, tid=1)
    b = pymodbus_frame(reply, tid=2)
    reader = FrameReader()
    stream = a + b
    frames = []
    for i in range(len(stream)):  # one byte at a time
        frames += reader.feed(stream[i:i + 1])
    assert [f.transaction for f in frames] == [1, 2]
    assert decode_registers(frames[0].pdu, 3, "t") == [1, 2, 65535]
    assert [f.transaction for f in FrameReader().feed(a + b)] == [1, 2]  # joined


@pytest.mark.parametrize(
    ("data", "message"),
    [(b"\x00\x01\x00\x05\x00\x06\x01\x04\x02\x00\x01", "protocol id 5"),
     (b"\x00\x01\x00\x00\x01\x06\x01\x04", "length 262"),
     (b"\x00\x01\x00\x00\x00\x01\x01", "length 1")],
)
def test_reader_rejects_broken_headers(data, message):
    with pytest.raises(MalformedFrame, match=message):
        FrameReader().feed(data)


def test_decoders_check_byte_counts():
    with pytest.raises(MalformedFrame, match="does not carry 3 registers"):
        decode_registers(b"\x04\x04\x00\x01\x00\x02", 3, "FC4")
    with pytest.raises(MalformedFrame, match="does not carry 16 bits"):
        decode_bits(b"\x02\x01\xff", 16, "FC2")
    assert decode_bits(b"\x02\x02\x05\x80", 16, "FC2")[:3] == [True, False, True]


class FakeServer:
    """A loopback server that answers each request with whatever ``answer`` returns."""

    def __init__(self, answer):
        self.answer = answer
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        conn, _ = self.listener.accept()
        with conn:
            conn.settimeout(5)
            while True:
                try:
                    head = conn.recv(7)
                except OSError:
                    return
                if len(head) < 7:
                    return
                tid, _, length, unit = struct.unpack(">HHHB", head)
                pdu = conn.recv(length - 1)
                for chunk in self.answer(tid, unit, pdu):
                    conn.sendall(chunk)

    def close(self):
        self.listener.close()


def client_for(server, timeout=0.2):
    c = ModbusTcpClient("127.0.0.1", server.port, 1, timeout)
    c.connect()
    return c


def test_exception_response_keeps_the_connection():
    server = FakeServer(lambda tid, unit, pdu: [encode_request(tid, unit, bytes([pdu[0] | 0x80, 2]))])
    c = client_for(server)
    with pytest.raises(ModbusExceptionResponse, match="FC4 address 9 count 1: exception 2 "
                                                      r"\(illegal data address\)"):
        c.read_registers(4, 9, 1)
    assert c.connected
    c.close()
    server.close()


def test_stale_replies_are_skipped_and_split_replies_reassembled():
    def answer(tid, unit, pdu):
        stale = encode_request((tid - 1) & 0xFFFF, unit, b"\x04\x02\x00\x09")
        good = encode_request(tid, unit, b"\x04\x02\x00\x2a")
        joined = stale + good
        return [joined[:5], joined[5:11], joined[11:]]

    server = FakeServer(answer)
    c = client_for(server)
    assert c.read_registers(4, 0, 1) == [42]
    assert c.stale_replies == 1
    c.close()
    server.close()


def test_silence_is_a_timeout_and_garbage_closes():
    server = FakeServer(lambda tid, unit, pdu: [])
    c = client_for(server, timeout=0.05)
    with pytest.raises(DeviceTimeoutError, match="no reply within 50 ms"):
        c.read_bits(2, 0, 8)
    assert c.connected  # a late reply would be skipped by its transaction id
    c.close()
    server.close()
    server = FakeServer(lambda tid, unit, pdu: [b"\x00\x01\x00\x07\x00\x03\x01\x02\x00"])
    c = client_for(server)
    with pytest.raises(MalformedFrame, match="protocol id 7"):
        c.read_bits(2, 0, 8)
    assert not c.connected
    server.close()


def test_wrong_function_or_unit_in_reply():
    server = FakeServer(lambda tid, unit, pdu: [encode_request(tid, 9, b"\x04\x02\x00\x01")])
    c = client_for(server)
    with pytest.raises(MalformedFrame, match="reply from unit 9"):
        c.read_registers(4, 0, 1)
    server.close()


def test_connect_refused_is_named():
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    listener.close()
    c = ModbusTcpClient("127.0.0.1", port, 1, 0.05)
    with pytest.raises(Exception, match=f"connect to 127.0.0.1:{port}"):
        c.connect()
