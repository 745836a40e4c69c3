"""The S7-1500 IO image over Modbus/TCP (MB_SERVER), as a ``hil.devices`` plug-in.

Light on purpose: the plug-in object and its tables import no fieldbus library; the driver
(``hil_devices.modbus.device``) is imported when a device is opened.
"""

from __future__ import annotations

from hil_devices.modbus.config import IoMap, ModbusConfig

from hil.config.profile import Profile
from hil.plugins import DevicePlugin, Opened
from hil.station.connected import give_up_s


def open_modbus(profile: Profile) -> Opened:
    from hil_devices.modbus.device import S7ModbusDevice

    config = profile.section("modbus", ModbusConfig)
    device = S7ModbusDevice(config, profile.section("io", IoMap), profile.axes,
                            profile.cycle.period_s,
                            give_up_s(profile.cycle))
    address = f"{config.host}:{config.port}"
    return Opened(device, f"S7 at {address}", address)


PLUGIN = DevicePlugin("modbus", "the S7-1500 IO image over Modbus/TCP (MB_SERVER)",
                      {"modbus": ModbusConfig, "io": IoMap}, open_modbus,
                      example=("gantry-emulated.toml",))
