"""Positioning a pneumatic axis on an on/off 5/3 valve, from transducer readings alone.

A closed-centre valve can only push, pull or hold, and the trapped air carries the piston on
after the valve closes. So the controller closes the valve early, when the stopping distance it
predicts (speed * ``stop_time_s``) would take the piston to the target, and corrects what is left
with short pulses once the axis stands still. Everything counts in cycles: no clock.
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
    def settled(self) -> bool:
        if len(self.history) < self.settle_cycles:
            return False
        recent = list(self.history)[-self.settle_cycles:]
        return max(recent) - min(recent) <= STILL_MM


def valve_command(target_mm: float, position_mm: float, speed_mm_s: float, band_mm: float,
                  stop_time_s: float) -> int:
    """+1 extend, -1 retract, 0 centre, for one axis this cycle."""
    error = target_mm - position_mm
    if abs(error) <= band_mm:
        return 0
    direction = 1 if error > 0 else -1
    coast = speed_mm_s * stop_time_s  # where the piston would stop if the valve closed now
    if direction * (error - coast) > band_mm / 2:
        return direction
    return 0
