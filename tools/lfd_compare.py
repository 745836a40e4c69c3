"""A dynamic movement primitive (DMP) as a target strategy, beside replay and the closed loop.

The baseline of the field for learning from demonstration, from dfki-ric's
``movement_primitives`` (the optional extra ``compare``): a 2-D discrete DMP with
``WEIGHTS_PER_DIM`` weights per axis, fitted to the learned transition states spread evenly
over ``duration_s``, and run closed loop through the same imitation as IPANnet: each state's
target is where the DMP goes in one state's time, integrated from where the transducers say the
carriage *is* (velocity from the last two states), so a push or another start is felt; a
``target`` command moves its goal. The targets go to the same ``hil.axis.Positioner`` and the
same on/off valves.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hil.commands import Target
from hil.contract import AXES
from hil.lfd.sensors import Sensors
from hil.lfd.targets import State

WEIGHTS_PER_DIM = 10
DT_S = 0.01
"""The DMP's integration step."""


def available() -> str | None:
    """None when the DMP can be used, else why not (the extra is missing)."""
    try:
        import movement_primitives.dmp  # noqa: F401
    except ImportError as exc:
        return f"movement_primitives is not installed (pip install .[compare]): {exc}"
    return None


class DmpStrategy:
    name = "dmp"

    def __init__(self, states: list[State], duration_s: float, lengths: dict[str, float]
                 ) -> None:
        from movement_primitives.dmp import DMP

        self.lengths = lengths
        self.count = len(states)
        self.per_state_s = duration_s / (self.count - 1)
        times = np.linspace(0.0, duration_s, self.count)
        path = np.array(states, dtype=float)
        self.dmp: Any = DMP(n_dims=2, execution_time=duration_s, dt=DT_S,
                            n_weights_per_dim=WEIGHTS_PER_DIM)
        self.dmp.imitate(times, path)
        self.goal = path[-1].copy()
        self.dmp.configure(start_y=path[0], goal_y=self.goal)
        self.last: np.ndarray | None = None
        self.final = False

    def next(self, n: int, sensors: Sensors) -> State | None:
        if self.final:
            return None
        here = np.array([sensors.mm(a) for a in AXES])
        if n == 1:
            self.dmp.configure(start_y=here, goal_y=self.goal)
            self.dmp.reset()
        velocity = np.zeros(2) if self.last is None else (here - self.last) / self.per_state_s
        self.last = here
        y, yd = here, velocity
        for _ in range(max(1, round(self.per_state_s / DT_S))):
            y, yd = self.dmp.step(y, yd, step_function="rk4")
        if n >= self.count - 1:
            self.final = True
            y = self.goal
        return (float(np.clip(y[0], 0.0, self.lengths["x"])),
                float(np.clip(y[1], 0.0, self.lengths["y"])))

    def retarget(self, command: Target) -> str:
        self.goal[AXES.index(command.axis)] = command.mm
        self.dmp.configure(goal_y=self.goal)
        return f"new {command.axis} target {command.mm:g} mm"
