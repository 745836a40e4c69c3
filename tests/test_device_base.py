"""The device lifecycle: no reads or writes outside ACTIVE, shutdown safe in any state, twice."""

import pytest

from devices.base import Device, DeviceStateError, State
from devices.sim import SimDevice
from hil import profile
from hil.image import InputImage, OutputImage


class Recording(Device):
    def __init__(self):
        super().__init__()
        self.calls = []

    def _on_configure(self):
        self.calls.append("configure")

    def _on_activate(self):
        self.calls.append("activate")

    def _on_deactivate(self):
        self.calls.append("deactivate")

    def _on_shutdown(self):
        self.calls.append("shutdown")

    def _read(self):
        return InputImage({}, {}, {})

    def _write(self, outputs):
        self.calls.append("write")


def test_lifecycle_order_and_state_errors():
    d = Recording()
    with pytest.raises(DeviceStateError, match="cannot read in state unconfigured"):
        d.read()
    d.configure()
    with pytest.raises(DeviceStateError, match="cannot write in state inactive"):
        d.write(OutputImage({}))
    with pytest.raises(DeviceStateError, match="cannot configure in state inactive"):
        d.configure()
    d.activate()
    d.read()
    d.write(OutputImage({}))
    d.shutdown()
    d.shutdown()  # twice: nothing more happens
    assert d.state is State.FINALIZED
    assert d.calls == ["configure", "activate", "write", "deactivate", "shutdown"]


def test_shutdown_from_any_state():
    d = Recording()
    d.shutdown()
    assert d.state is State.FINALIZED and d.calls == ["shutdown"]


def test_the_shipped_mock_component_leaves_valves_safe():
    d = SimDevice(profile.load())
    d.configure()
    d.activate()
    d.write(OutputImage({"x_extend": True, "magnet": True}, {"heartbeat": 1}))
    d.shutdown()
    bits = d.station.commanded
    assert not bits.x_extend and bits.magnet  # valves safe, the workpiece kept
