"""The device lifecycle every driver follows (after ros2_control's hardware components).

    UNCONFIGURED --configure--> INACTIVE --activate--> ACTIVE --deactivate--> INACTIVE
          any --shutdown--> FINALIZED (safe to call again)

``read`` and ``write`` are called once per cycle by the cycle loop and only in ACTIVE; outputs
are never written in any other state. A communication fault does not raise out of ``read``: it
comes back as an image with ``ok`` False and a named ``fault``, so the loop keeps its schedule
while the driver reconnects with backoff.
"""

from __future__ import annotations

import abc
import enum

from hil.image import InputImage, OutputImage


class DeviceError(Exception):
    """Base of every device error."""


class DeviceConfigurationError(DeviceError):
    """The configuration cannot work (bad address map, unknown interface, ...)."""


class DeviceOperationError(DeviceError):
    """A request failed: connection lost, exception response, malformed reply."""


class DeviceTimeoutError(DeviceOperationError):
    """No reply within the request timeout."""


class DeviceStateError(DeviceError):
    """A lifecycle call in the wrong state (a programming error, not a field fault)."""


class State(enum.Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


class Device(abc.ABC):
    """One I/O device behind the process image."""

    def __init__(self) -> None:
        self.state = State.UNCONFIGURED

    def configure(self) -> None:
        self._require(State.UNCONFIGURED, "configure")
        self._on_configure()
        self.state = State.INACTIVE

    def activate(self) -> None:
        self._require(State.INACTIVE, "activate")
        self._on_activate()
        self.state = State.ACTIVE

    def deactivate(self) -> None:
        """Write the safe outputs (best effort) and leave ACTIVE."""
        self._require(State.ACTIVE, "deactivate")
        try:
            self._on_deactivate()
        finally:
            self.state = State.INACTIVE

    def shutdown(self) -> None:
        """Release everything; safe to call in any state, and twice."""
        if self.state is State.FINALIZED:
            return
        if self.state is State.ACTIVE:
            self.deactivate()
        self._on_shutdown()
        self.state = State.FINALIZED

    def read(self) -> InputImage:
        self._require(State.ACTIVE, "read")
        return self._read()

    def write(self, outputs: OutputImage) -> None:
        self._require(State.ACTIVE, "write")
        self._write(outputs)

    def _require(self, state: State, action: str) -> None:
        if self.state is not state:
            raise DeviceStateError(f"{type(self).__name__}: cannot {action} in state "
                                   f"{self.state.value} (needs {state.value})")

    def _on_configure(self) -> None:
        """Check the configuration, prepare requests."""

    def _on_activate(self) -> None:
        """Open connections (a failed first connect may be left to the reconnect logic)."""

    def _on_deactivate(self) -> None:
        """Write the safe state, close connections."""

    def _on_shutdown(self) -> None:
        """Release what configure took."""

    @abc.abstractmethod
    def _read(self) -> InputImage: ...

    @abc.abstractmethod
    def _write(self, outputs: OutputImage) -> None: ...
