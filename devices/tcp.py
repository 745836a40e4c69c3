"""What the TCP drivers (Modbus/TCP, S7 communication) ask of the kernel for their sockets."""

from __future__ import annotations

import contextlib
import socket

LOST_AFTER_S = 1.0
"""A PLC whose network stack stops acknowledging (unplugged, powered off) is a lost connection
after this long: the kernel says so (TCP_USER_TIMEOUT for data in flight, keepalive probes for
an idle link). A PLC that acknowledges but answers late (a station process on a busy host) is
not lost: that is the cycle's timeouts and ``io_fault_after_ms``."""


def lost_after(sock: socket.socket, seconds: float) -> None:
    """Ask the kernel to end the connection when the peer has not acknowledged for
    ``seconds`` (where the platform has the options: Linux)."""
    ms = int(seconds * 1000)
    with contextlib.suppress(AttributeError, OSError):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_USER_TIMEOUT, ms)
    with contextlib.suppress(AttributeError, OSError):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        idle = max(1, int(seconds / 2))
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_KEEPIDLE, idle)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_KEEPINTVL, idle)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_KEEPCNT, 2)
