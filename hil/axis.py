"""Positioning a pneumatic axis on an on/off 5/3 valve, from transducer readings alone.

A closed-centre valve can only push, pull or hold, and the trapped air carries the piston on
after the valve closes. So the controller closes the valve early, when the stopping distance it
predicts (speed * ``stop_time_s``) would take the piston to the target, and corrects what is left
with short pulses once the axis stands still. Everything counts in cycles: no clock.

A standing axis is judged by the mean of its settle window (``AxisTracker.position``), not by
the last reading: with single readings, transducer noise (0.3 mm, 1 sigma) around the edge of
the band made the command flicker on and off every cycle, too short for the valve's switching
time (20 ms) to open it, and the state timed out just outside the band (seen over CAN). The
mean of 15 readings has a noise of 0.08 mm, and the axis does not move while it stands; a small
hysteresis (a standing axis starts a correction only beyond ``band + hysteresis``) keeps even a
mean that sits on the edge from toggling the valve.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

STILL_MM = 2.0
"""An axis whose readings stayed within this band for the settle time stands still (the
transducer noise of about 0.3 mm spans about 1 mm over 15 readings)."""


@dataclass
class AxisTracker:
    """Speed estimate and standstill detection from the position readings of each cycle."""

    period_s: float
    settle_cycles: int
    window: int = 5
    history: deque[float] = field(default_factory=deque)

    def update(self, mm: float) -> None:
        self.history.append(mm)
        if len(self.history) > max(self.window, self.settle_cycles):
            self.history.popleft()

    def reset(self) -> None:
        self.history.clear()

    @property
    def speed(self) -> float:
        """mm/s: least-squares slope of the last ``window`` readings; 0 until there are two."""
        n = min(self.window, len(self.history))
        if n < 2:
            return 0.0
        h = list(self.history)[-n:]
        mean_k = (n - 1) / 2
        mean_x = sum(h) / n
        num = sum((k - mean_k) * (x - mean_x) for k, x in enumerate(h))
        den = sum((k - mean_k) ** 2 for k in range(n))
        return num / den / self.period_s

    @property
    def position(self) -> float:
        """The mean of the settle window once the axis stands still, else the last reading."""
        if not self.settled:
            return self.history[-1]
        recent = list(self.history)[-self.settle_cycles:]
        return sum(recent) / len(recent)

    @property
    def settled(self) -> bool:
        if len(self.history) < self.settle_cycles:
            return False
        recent = list(self.history)[-self.settle_cycles:]
        return max(recent) - min(recent) <= STILL_MM


def valve_command(target_mm: float, position_mm: float, speed_mm_s: float, band_mm: float,
                  stop_time_s: float, holding: bool = False, hysteresis_mm: float = 0.0) -> int:
    """+1 extend, -1 retract, 0 centre, for one axis this cycle. ``holding``: the valve was
    centred last cycle (a correction then needs ``band + hysteresis``)."""
    error = target_mm - position_mm
    if abs(error) <= band_mm + (hysteresis_mm if holding else 0.0):
        return 0
    direction = 1 if error > 0 else -1
    coast = speed_mm_s * stop_time_s  # where the piston would stop if the valve closed now
    if direction * (error - coast) > band_mm / 2:
        return direction
    return 0
