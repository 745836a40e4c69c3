"""A CAN bus between processes on machines without SocketCAN: a socketcand-protocol hub.

Each client (python-can's ``socketcand`` interface) connects over TCP on 127.0.0.1 and is greeted
with ``< hi >``; ``< open CHANNEL >`` and ``< rawmode >`` are each answered with ``< ok >`` alone
(python-can compares the whole first reply), and from then on every ``< send ID DLC B0 .. >``
a client writes is relayed to every other client on the same channel as
``< frame ID SECS.USECS HEXDATA >``, like frames on one bus. A test may inject an error frame
with ``< inject-error ID >`` (hub-only); it reaches the other clients as ``< error ID SECS >``.

Against a real socketcand daemon: only raw mode (no BCM, no ``< filter >``, no isotp or
control mode), no CAN FD, no bit timing or bus state of a real controller (error frames only
when injected), no UDP discovery beacon, TCP on loopback only, timestamps from the hub's clock,
and a sender does not get its own frames back (as socketcan without recv_own_msgs). Frames to
a new client wait ``GRACE_S`` after its last ``< ok >`` so they cannot arrive in the same read
as the handshake reply.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import time

from tools import serving

GRACE_S = 0.05
MAX_LINE = 256


class Client:
    def __init__(self, writer: asyncio.StreamWriter) -> None:
        self.writer = writer
        self.channel: str | None = None
        self.raw = False
        self.ready_at = 0.0
        self.pending: list[bytes] = []

    def deliver(self, line: bytes) -> None:
        if time.monotonic() < self.ready_at:
            self.pending.append(line)
            return
        if self.pending:
            self.writer.write(b"".join(self.pending))
            self.pending.clear()
        self.writer.write(line)


class Hub:
    def __init__(self) -> None:
        self.clients: set[Client] = set()
        self.relayed = 0
        self.rejected = 0

    async def serve_client(self, reader: asyncio.StreamReader,
                           writer: asyncio.StreamWriter) -> None:
        client = Client(writer)
        self.clients.add(client)
        writer.write(b"< hi >")
        try:
            buffer = b""
            while True:
                data = await reader.read(4096)
                if not data:
                    return
                buffer += data
                while b">" in buffer:
                    message, _, buffer = buffer.partition(b">")
                    start = message.rfind(b"<")
                    if start >= 0:
                        self.handle(client, message[start + 1:].decode("ascii", "replace"))
                if len(buffer) > MAX_LINE:
                    buffer = b""
                    self.rejected += 1
                await writer.drain()
        except (ConnectionError, asyncio.IncompleteReadError, asyncio.CancelledError):
            return  # the client left, or the hub is shutting down
        finally:
            self.clients.discard(client)
            writer.close()

    def handle(self, client: Client, text: str) -> None:
        words = text.split()
        if not words:
            return
        command = words[0]
        if command == "open" and len(words) == 2:
            client.channel = words[1]
            client.writer.write(b"< ok >")
        elif command == "rawmode" and client.channel is not None:
            client.raw = True
            client.ready_at = time.monotonic() + GRACE_S
            client.writer.write(b"< ok >")
        elif command == "send" and client.raw:
            self.relay_frame(client, words[1:])
        elif command == "inject-error" and len(words) == 2 and client.channel is not None:
            self.broadcast(client, f"< error {words[1]} {time.time():.6f} >".encode())
        else:
            self.rejected += 1
            client.writer.write(b"< error unknown command >")

    def relay_frame(self, sender: Client, fields: list[str]) -> None:
        try:
            ident, dlc = fields[0], int(fields[1], 16)
            data = bytes(int(b, 16) for b in fields[2:2 + dlc])
            int(ident, 16)
        except (IndexError, ValueError):
            self.rejected += 1
            return
        if len(data) != dlc or dlc > 8 or len(ident) not in (3, 8):
            self.rejected += 1
            return
        self.broadcast(sender, f"< frame {ident} {time.time():.6f} {data.hex().upper()} >"
                       .encode())

    def broadcast(self, sender: Client, line: bytes) -> None:
        for other in self.clients:
            if other is not sender and other.raw and other.channel == sender.channel:
                other.deliver(line)
        self.relayed += 1


async def serve(port: int, announce: bool = True) -> None:
    hub = Hub()
    server = await asyncio.start_server(hub.serve_client, "127.0.0.1", port)
    if announce:
        serving.announce(server.sockets[0].getsockname()[1])
    stop = serving.stop_on_signals()
    async with server:
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=GRACE_S)
            for client in list(hub.clients):  # release frames held past a handshake
                if client.pending and time.monotonic() >= client.ready_at:
                    client.writer.write(b"".join(client.pending))
                    client.pending.clear()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=int, default=0,
                        help="TCP port on 127.0.0.1 (default 0: the OS chooses)")


def run(args: argparse.Namespace) -> int:
    asyncio.run(serve(args.port))
    return 0
