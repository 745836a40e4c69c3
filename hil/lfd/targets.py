"""Where the imitation goes next: the target strategy, replaceable.

- ``Replay`` drives the learned transition states as they were stored.
- ``ClosedLoop`` computes each next state with the cell equation, Eq. (8), from the *measured*
  position towards the goal: the axis's live cascade gets the reading as its current output
  and the goal as its pattern; one step of the equation gives the next target. So a pushed
  axis or a goal moved during the move (``target x=MM``) still converges, as a learned cell
  does towards its pattern. Once a step is smaller than the positioning band the last state is
  the goal itself (the equation's fixed point).
"""

from __future__ import annotations

from typing import Protocol

from hil.commands import Target
from hil.contract import AXES
from hil.lfd.learning import Learning
from hil.lfd.sensors import Sensors
from hil.net import Cascade, Trajectory

State = tuple[float, float]


class TargetStrategy(Protocol):
    name: str

    def next(self, n: int, sensors: Sensors) -> State | None:
        """The target of state ``n`` (1 is the first after the start), or None: the last was
        the end."""

    def retarget(self, command: Target) -> str:
        """A new goal from the operator; the event that says what became of it."""


class Replay:
    name = "replay"

    def __init__(self, states: list[State]) -> None:
        self.states = states

    def next(self, n: int, sensors: Sensors) -> State | None:
        return self.states[n] if n < len(self.states) else None

    def retarget(self, command: Target) -> str:
        return f"{command.text}: ignored: replay follows the stored states"


class ClosedLoop:
    name = "closed_loop"

    def __init__(self, learning: Learning, trajectory: Trajectory, states: list[State],
                 lengths: dict[str, float], band_mm: float) -> None:
        self.lengths = lengths
        self.band_mm = band_mm
        self.limit = max(3 * len(states), 40)
        self.goal = {a: learning.history[a][-1][0] for a in AXES}
        """The pattern each axis converges to (a fraction of the axis)."""
        names = learning.names
        self.index = {"x": names["x"].index(trajectory.x_cell),
                      "y": names["y"].index(trajectory.y_cell)}
        self.live: dict[str, Cascade] = {}
        for a in AXES:
            live = learning.cascade(a)
            live.outputs = list(learning.history[a][0])
            self.live[a] = live
        self.final = False

    def next(self, n: int, sensors: Sensors) -> State | None:
        if self.final or n > self.limit:
            return None
        target = []
        for a in AXES:
            live, i = self.live[a], self.index[a]
            live.outputs[i] = min(1.0, max(0.0, sensors.position(a).fraction))
            live.step(self.goal[a])
            target.append(live.outputs[i] * self.lengths[a])
        if all(abs(t - sensors.mm(a)) <= self.band_mm for t, a in zip(target, AXES, strict=True)):
            self.final = True
            return (self.goal["x"] * self.lengths["x"], self.goal["y"] * self.lengths["y"])
        return (target[0], target[1])

    def retarget(self, command: Target) -> str:
        # range-checked at the edge (hil.commands); the clamp keeps the cell equation's
        # pattern a degree in [0, 1] whatever calls this
        self.goal[command.axis] = min(1.0, max(0.0, command.mm / self.lengths[command.axis]))
        return f"new {command.axis} target {command.mm:g} mm"
