"""The lifecycle of a device behind one connection (a PLC over TCP), whatever its protocol.

What every such driver does the same way lives here, once: connect and check the connection
before it is used (a refusal on the first connection is a configuration error, on a later one
a fault); a request that times out keeps the connection, so a reply late from a busy host is
still taken, until the peer has been silent for ``give_up_s`` and at least ``MAX_TIMEOUTS``
timeouts in a row. The check is requests too: one that times out keeps the connection,
unchecked, and the next cycle checks again (a station process that accepted the connection and
waits for the CPU of a busy host answers a moment later; closed, the connection would wait out
a backoff delay, and a few of those in a row are longer than ``io_fault_after_ms``: a stall of
the host made a fault that waits for an operator). A lost connection is closed and a new one
tried once the backoff delay has passed (``hil.station.backoff``), a cycle that connects or
checks doing nothing else; the delay starts again only after a whole good read. Faults never
raise out of ``read``/``write``: the last image comes back with ``ok`` False and the fault
named. A driver says how to connect and check (its link and ``_probe``), what a read asks and
how its reply becomes the image, and how the outputs are written.
"""

from __future__ import annotations

import abc
import time
from typing import ClassVar, Generic, Protocol, TypeVar

from hil.config.tables import CycleConfig
from hil.station.backoff import Backoff
from hil.station.device import (
    Device,
    DeviceConfigurationError,
    DeviceOperationError,
    DeviceTimeoutError,
)
from hil.station.image import InputImage, OutputImage

MAX_TIMEOUTS = 3
GIVE_UP_S = 10.0
"""A connected PLC that acknowledges every request but answers none for this long has its
connection closed and a new one made (a server hung behind a live network stack): long after
the process has faulted on the silence, so a station that is only slow (an emulator waiting for
the CPU of a busy host) is not made slower by reconnects. A PLC that stops acknowledging is
lost sooner, by the kernel (the driver's socket options)."""

Reply = TypeVar("Reply")


def give_up_s(cycle: CycleConfig) -> float:
    """How long a connected PLC may stay silent: ``GIVE_UP_S``, and at least twice the time
    after which the cycle faults on the silence."""
    return max(GIVE_UP_S, 2 * cycle.io_fault_after_s)


class Link(Protocol):
    """The connection a driver's device talks over."""

    connects: int
    answered_at: float
    """``time.monotonic()`` when the last reply came (or the connection was made)."""

    @property
    def where(self) -> str: ...

    @property
    def connected(self) -> bool: ...

    def connect(self) -> None: ...

    def close(self) -> None: ...


class ConnectedDevice(Device, Generic[Reply]):
    refusals: ClassVar[tuple[type[Exception], ...]] = ()
    """Errors of a connection's check that mean the configuration does not fit the peer."""

    def __init__(self, link: Link, backoff: Backoff, give_up_s: float) -> None:
        """``give_up_s``: how long a connected peer may stay silent before its connection is
        closed (at least ``MAX_TIMEOUTS`` timeouts in a row)."""
        super().__init__()
        self.link = link
        self.backoff = backoff
        self.give_up_s = give_up_s
        self.fault: str | None = None
        self.failures = 0
        self.timeouts_in_a_row = 0
        self.checked = False
        """The connection's check passed (a connection is used only then)."""
        self._last = InputImage({}, {}, {}, ok=False, fault="not read yet")

    @property
    def connects(self) -> int:
        return self.link.connects

    @property
    def where(self) -> str:
        return self.link.where

    @property
    def usable(self) -> bool:
        """Connected, and the connection's check passed."""
        return self.checked and self.link.connected

    def _on_activate(self) -> None:
        self._connect(self._cycle_start(), first=True)

    def _on_deactivate(self) -> None:
        self.link.close()

    def _on_shutdown(self) -> None:
        self.link.close()

    # --- what a driver says -----------------------------------------------------------

    @abc.abstractmethod
    def _probe(self) -> None:
        """Check a new connection before it is used (raise one of ``refusals`` for a
        configuration that does not fit the peer)."""

    @abc.abstractmethod
    def _read_reply(self) -> Reply:
        """One cycle's read over the connection (raises DeviceOperationError)."""

    @abc.abstractmethod
    def _took(self, reply: Reply) -> InputImage:
        """The image of a good read's reply."""

    @abc.abstractmethod
    def _write_outputs(self, outputs: OutputImage) -> None:
        """One cycle's write over the connection (raises DeviceOperationError)."""

    @abc.abstractmethod
    def _answered(self, exc: DeviceOperationError) -> bool:
        """Whether ``exc`` is the peer's answer (the connection is fine)."""

    def _cycle_start(self) -> float:
        """The time a read or a connect starts at."""
        return time.monotonic()

    def _forget(self) -> None:
        """Drop what the connection had in flight (it is gone, or a new one is made)."""

    # --- connection -------------------------------------------------------------------

    def _connect(self, now: float, first: bool = False) -> bool:
        """Connect and check the connection; False (fault recorded) if either fails: a failed
        connect is lost, a check that timed out is kept unchecked (``_check``)."""
        self._forget()
        self.checked = False
        try:
            self.link.connect()
        except DeviceOperationError as exc:
            self._lost(exc, now)
            return False
        self.timeouts_in_a_row = 0
        return self._check(now, first)

    def _check(self, now: float, first: bool = False) -> bool:
        """Check the connection before it is used; False (fault recorded) if the check fails.
        A refusal on the first connection is a configuration error, on a later one a lost
        connection; a timeout is a request's (``_fail``): the connection is kept, unchecked,
        until the peer has been silent for ``give_up_s``."""
        try:
            self._probe()
        except self.refusals as exc:
            self.link.close()
            if first:
                raise DeviceConfigurationError(str(exc)) from None
            self._lost(DeviceOperationError(str(exc)), now)
            return False
        except DeviceOperationError as exc:
            self._fail(exc, now)
            return False
        self.checked = True
        self.timeouts_in_a_row = 0
        return True

    def _lost(self, exc: DeviceOperationError, now: float) -> None:
        self._forget()
        self.checked = False
        self.failures += 1
        self.fault = str(exc)
        self.timeouts_in_a_row = 0
        self.link.close()
        self.backoff.failed(now)

    def _fail(self, exc: DeviceOperationError, now: float) -> None:
        self.failures += 1
        self.fault = str(exc)
        if isinstance(exc, DeviceTimeoutError) and self.link.connected:
            self.timeouts_in_a_row += 1
            silent_s = now - self.link.answered_at
            if self.timeouts_in_a_row < MAX_TIMEOUTS or silent_s < self.give_up_s:
                return  # keep the connection: the reply may still come
            exc = DeviceTimeoutError(f"{exc}; silent for {silent_s * 1000:.0f} ms "
                                     f"({self.timeouts_in_a_row} timeouts in a row): "
                                     f"connection closed")
        elif self._answered(exc):
            return
        self._lost(exc, now)

    # --- the cycle --------------------------------------------------------------------

    def _read(self) -> InputImage:
        now = self._cycle_start()
        if not self.usable:
            # a cycle that connects or checks does nothing else: the read comes next cycle,
            # so a reconnect costs no more of a cycle than a read does
            if self.link.connected:
                checked = self._check(now)
            else:
                checked = self.backoff.due(now) and self._connect(now)
            if checked:
                self.fault = f"connected to {self.where} again"
            return self._faulted()
        try:
            reply = self._read_reply()
        except DeviceOperationError as exc:
            self._fail(exc, now)
            return self._faulted()
        self.timeouts_in_a_row = 0
        self.backoff.succeeded()
        self.fault = None
        self._last = self._took(reply)
        return self._last

    def _faulted(self) -> InputImage:
        last = self._last
        if self.link.connected:
            fault = str(self.fault)
        else:
            wait_ms = self.backoff.wait_s(time.monotonic()) * 1000
            fault = f"{self.fault} (reconnect in {wait_ms:.0f} ms)"
        return last._replace(ok=False, fault=fault)

    def _write(self, outputs: OutputImage) -> None:
        if not self.usable:
            return
        try:
            self._write_outputs(outputs)
        except DeviceOperationError as exc:
            self._fail(exc, time.monotonic())
