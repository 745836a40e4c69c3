"""The emulated station's profile tables: ``[plant]`` (with ``[plant.x]``, ``[plant.y]``) and
``[tutor]``. A real PLC's profile has neither; the in-process device and both emulators read
them."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from hil.profile import Profile, Range, Seconds, Table

EMULATOR_WORDS = ("status", "watchdog_trips", "workpiece_x", "workpiece_y", "workpiece_held",
                  "fault_inject", "requests", "exceptions")
"""The emulator's own data-block words beyond the station contract: MB_SERVER-like status and
counters, and the test bench's workpiece position and fault injection."""


class AxisPlant(Table):
    """One pneumatic rodless cylinder on a 5/3 closed-centre valve."""

    stroke_mm: Annotated[float, Range(1)]
    """To the end stop; readings beyond the axis length are overshoot."""
    speed_mm_s: Annotated[float, Range(1)]
    time_constant_s: Annotated[float, Range(0.001, 5)]
    stop_lag_s: Annotated[float, Range(0, 1)] = 0.02
    """The valve's switching time."""
    spring_hz: Annotated[float, Range(0.1, 100)] = 4.0
    damping: Annotated[float, Range(0.05, 5)] = 0.6
    noise_mm: Annotated[float, Range(0, 50)] = 0.3
    """Transducer noise, 1 sigma."""


class PlantConfig(Table):
    seed: Annotated[int, Range(0, 2**63)] = 1
    """Of the transducer noise and the tutor (numpy's generator takes no negative seed)."""
    step_ms: Annotated[float, Range(0.1, 20)] = 1.0
    x: AxisPlant
    y: AxisPlant
    z_travel_mm: Annotated[float, Range(1)] = 20.0
    z_speed_mm_s: Annotated[float, Range(1)] = 100.0
    grip_radius_mm: Annotated[float, Range(0)] = 15.0
    watchdog_ms: Annotated[float, Range(1)] = 200.0
    """Heartbeat unchanged this long: the valves drop to the safe state."""

    step_s = Seconds("step_ms")
    watchdog_s = Seconds("watchdog_ms")

    def problems(self, profile: Profile) -> Iterator[tuple[str, str]]:
        for key, axis in (("x", self.x), ("y", self.y)):
            length = profile.axes[key]
            if axis.stroke_mm < length:
                yield f"{key}.stroke_mm", (f"{axis.stroke_mm:g} is shorter than the axis length "
                                           f"axes.{key}.length_mm = {length:g}")


class TutorConfig(Table):
    aim_sigma_mm: Annotated[float, Range(0)] = 6.0
    reaction_ms: Annotated[float, Range(0)] = 60.0
    pause_ms: Annotated[float, Range(0)] = 150.0
    short_every: Annotated[int, Range(0, 10**6)] = 4
    short_mm: Annotated[float, Range(0)] = 25.0

    reaction_s = Seconds("reaction_ms")
    pause_s = Seconds("pause_ms")


STATION_TABLES: dict[str, type[Table]] = {"plant": PlantConfig, "tutor": TutorConfig}
"""What every emulated station reads, in process or behind a fieldbus."""


class StationSetup:
    """The station's tables of one profile, and the axis lengths (the scaling)."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self.plant = profile.section("plant", PlantConfig)
        self.tutor = profile.section("tutor", TutorConfig)
        self.lengths = profile.axes

