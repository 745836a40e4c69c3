"""The pick-and-place sequence as a table: each step sets Z and the magnet and ends on a
condition; MOVE and HOLD (carrying the workpiece through the states) sit in the middle."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Step(enum.Enum):
    Z_DOWN = "z_down"
    GRIP = "grip"
    LIFT = "lift"
    MOVE = "move"
    HOLD = "hold"
    PLACE = "place"
    RELEASE = "release"
    RAISE = "raise"
    DONE = "done"


class Until(enum.Enum):
    Z_DOWN = "Z reports down"
    TIMER = "the Z time has passed"
    Z_UP = "Z reports up"
    Z_UP_AND_TIMER = "Z reports up and the Z time has passed"


@dataclass(frozen=True)
class Action:
    z_down: bool
    magnet: bool
    until: Until
    then: Step


SEQUENCE = {
    # pick at the origin, carry the workpiece through the transition states, put it down
    Step.Z_DOWN: Action(True, False, Until.Z_DOWN, Step.GRIP),
    Step.GRIP: Action(True, True, Until.TIMER, Step.LIFT),
    Step.LIFT: Action(False, True, Until.Z_UP, Step.MOVE),
    Step.PLACE: Action(True, True, Until.Z_DOWN, Step.RELEASE),
    Step.RELEASE: Action(True, False, Until.TIMER, Step.RAISE),
    Step.RAISE: Action(False, False, Until.Z_UP_AND_TIMER, Step.DONE),
}


def reached(until: Until, bits: dict[str, bool], waited: bool) -> bool:
    return {Until.Z_DOWN: bits["z_down"], Until.TIMER: waited, Until.Z_UP: bits["z_up"],
            Until.Z_UP_AND_TIMER: bits["z_up"] and waited}[until]
