"""The learning-from-demonstration process as the program of the cycle.

``Program.step(inputs, slot, commands)`` is the whole program: a deterministic function of its
own state, the input image, the slot number (time = slot * period) and the operator commands of
that cycle. No clock, no I/O, no randomness: a journal of (inputs, slot, commands) replays it bit
for bit.

The process (the paper's Section 4):
  HOME -> UNLEARN (pattern 0 until every cell shows 0) ->
  DEMO_X -> HOME -> DEMO_Y (teleoperation: the joystick drives the valves; at the end of each
      stroke the transducer reading is one Refresh of the first cell of that axis's cascade)
      or SIMULATE (the paper's pattern sequence on both cascades) ->
  HOME -> IMITATE (pick the workpiece at the origin, carry it through the transition states of
      the chosen trajectory, put it down) -> DONE
A fault (device, transducer, watchdog) puts the valves in the safe state and the phase in FAULT;
when the fault clears the program waits in HOLD, without moving, until a ``resume`` command,
then homes and repeats the interrupted phase.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hil.axis import AxisTracker, Positioner, PositionerConfig
from hil.commands import Command, Fault, Resume, Stop, Target
from hil.contract import safe_bits
from hil.image import InputImage, OutputImage, Position, scale
from hil.net import Cascade, Trajectory, classify, trajectories
from hil.profile import Profile
from hil.s7_analog import to_signed

AXES = ("x", "y")
STROKE_MIN_FRACTION = 0.5
"""A teleoperated stroke that ends below half the axis is an aborted stroke, not a pattern."""
UNLEARN_LIMIT_CYCLES = 2000
HOME_LIMIT_S = 10.0


class Phase(enum.IntEnum):
    """Also written to the PLC (lfd_phase) so the HMI can prompt the tutor."""

    IDLE = 0
    HOME = 1
    UNLEARN = 2
    DEMO_X = 3
    DEMO_Y = 4
    SIMULATE = 5
    IMITATE = 6
    DONE = 7
    FAULT = 8
    HOLD = 9


DEMO_AXIS = {Phase.DEMO_X: "x", Phase.DEMO_Y: "y"}

GRIPPER_STEPS = {
    # step: (Z down, magnet, done when, next step). Pick at the origin, then "move" through
    # the transition states, then put down.
    "z_down": (True, False, "z_down", "grip"),
    "grip": (True, True, "timer", "lift"),
    "lift": (False, True, "z_up", "move"),
    "place": (True, True, "z_down", "release"),
    "release": (True, False, "timer", "raise"),
    "raise": (False, False, "z_up_and_timer", "done"),
}


def workpiece_mm(inputs: InputImage) -> tuple[float, float]:
    """Where the station says the workpiece is (data block words, 0.1 mm)."""
    return (to_signed(inputs.data["workpiece_x"]) / 10,
            to_signed(inputs.data["workpiece_y"]) / 10)


@dataclass(frozen=True)
class Stroke:
    axis: str
    number: int
    raw: int
    mm: float
    fraction: float
    pattern: float
    clamped: bool
    outputs: list[float]


@dataclass(frozen=True)
class StateResult:
    """One transition state of the imitation: where it should go, where it went."""

    n: int
    target_mm: tuple[float, float]
    reached_mm: tuple[float, float]
    """The transducer readings when the program took the state as reached."""
    workpiece_mm: tuple[float, float]
    """Where the carried workpiece was at that moment, from the station's data block: an
    independent measurement (no transducer noise)."""
    timed_out: bool

    @property
    def error_mm(self) -> tuple[float, float]:
        return (self.reached_mm[0] - self.target_mm[0], self.reached_mm[1] - self.target_mm[1])

    @property
    def distance_mm(self) -> float:
        return math.hypot(*self.error_mm)


@dataclass
class Imitation:
    targets: list[tuple[float, float]]
    step: str = "z_down"
    n: int = 1
    timer: int = 0
    results: list[StateResult] = field(default_factory=list)
    still: int = 0
    """Cycles the final state has been held in the band."""
    final: bool = False
    """Closed loop: the goal itself has been issued as the last state."""
    workpiece_mm: tuple[float, float] | None = None


class Program:
    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self.cfg = profile.lfd
        self.period = profile.cycle.period_s
        self.lengths = dict(profile.axes)
        cells = self.cfg.cells
        self.names = {"x": [f"k2{i + 1}" for i in range(cells)],
                      "y": [f"k1{i + 1}" for i in range(cells)]}
        self.cascades = {a: Cascade(cells, self.cfg.lf, self.cfg.compensated, names=self.names[a])
                         for a in AXES}
        settle = max(1, round(self.cfg.settle_s / self.period))
        self.trackers = {a: AxisTracker(self.period, settle) for a in AXES}
        positioning = PositionerConfig(
            self.cfg.band_mm, self.cfg.band_hysteresis_mm, self.cfg.stop_time_s,
            self.cfg.pulse_below_mm, max(1, math.ceil(self.cfg.min_pulse_s / self.period)),
            max(1, math.ceil(self.cfg.max_pulse_s / self.period)))
        self.positioners = {a: Positioner(positioning) for a in AXES}
        self.positions: dict[str, Position | None] = dict.fromkeys(AXES)
        self.plan: deque[Phase] = deque([Phase.HOME, Phase.UNLEARN])
        if self.cfg.demonstration == "teleoperation":
            self.plan.extend([Phase.DEMO_X, Phase.HOME, Phase.DEMO_Y])
        else:
            self.plan.append(Phase.SIMULATE)
        self.plan.extend([Phase.HOME, Phase.IMITATE, Phase.DONE])
        self.phase = Phase.IDLE
        self.interrupted: Phase | None = None
        self.phase_slot = 0
        self.slot = 0
        self.fault: str | None = None
        self.io_lost_since: int | None = None
        self.io_fault: str | None = None
        """The first fault of the current device outage."""
        self.events: list[tuple[int, str]] = []
        self.history: dict[str, list[list[float]]] = {a: [] for a in AXES}
        self.patterns: dict[str, list[float]] = {a: [] for a in AXES}
        self.strokes: list[Stroke] = []
        self.aborted_strokes = 0
        self.clamped_patterns = 0
        self.stroke_state = "armed"
        self.simulated = 0
        self.magnet = False
        self.imitation: Imitation | None = None
        self.goal: dict[str, float] = {}
        """Closed loop: the pattern each axis converges to (fraction of the axis)."""
        self.live: dict[str, Cascade] = {}
        """Closed loop: each axis's cascade, fed back with the measured position."""
        self._live_index: dict[str, int] = {}
        self._target: tuple[float, float] = (0.0, 0.0)
        self.trajectory_states: list[tuple[float, float]] = []
        self.done = False

    # --- the cycle ----------------------------------------------------------------------

    def step(self, inputs: InputImage, slot: int, commands: tuple[Command, ...] = ()
             ) -> OutputImage:
        self.slot = slot
        for command in commands:
            self._command(command)
        running = self._check_device(inputs)
        if running:
            fault = self._read(inputs)
            if fault is not None:
                if self.phase is not Phase.FAULT:
                    self._enter_fault(fault)
            elif self.phase is Phase.FAULT:
                self._set_phase(Phase.HOLD, f"fault cleared ({self.fault}); holding until resume")
            if self.phase is Phase.IDLE:
                self._next_phase()
        if running and self.phase not in (Phase.FAULT, Phase.HOLD, Phase.DONE):
            bits = self._run_phase(inputs)
        else:
            bits = self._safe_bits()
        self.magnet = bits["magnet"]
        return OutputImage(bits, {"heartbeat": slot & 0xFFFF, "lfd_phase": int(self.phase)})

    def _check_device(self, inputs: InputImage) -> bool:
        """False while the device fails (the valves are held safe); a failure that lasts
        ``io_fault_after_ms`` faults the process."""
        if inputs.ok:
            if self.io_lost_since is not None:
                lost_s = (self.slot - self.io_lost_since) * self.period
                self._event(f"device back after {lost_s * 1000:.0f} ms")
                self.io_lost_since = None
                # gone for longer than the limit, even if no cycle saw it that long (the
                # bridge itself was stopped meanwhile): the motion was not supervised
                if (lost_s >= self.profile.cycle.io_fault_after_s
                        and self.phase not in (Phase.FAULT, Phase.HOLD)):
                    self._enter_fault(f"device: {self.io_fault} ({lost_s * 1000:.0f} ms)")
            return True
        if self.io_lost_since is None:
            self.io_lost_since = self.slot
            self.io_fault = inputs.fault
            self._event(f"device fault: {inputs.fault}; valves safe")
        lost_s = (self.slot - self.io_lost_since) * self.period
        if lost_s >= self.profile.cycle.io_fault_after_s and self.phase not in (Phase.FAULT,):
            self._enter_fault(f"device: {inputs.fault}")
        return False

    def _read(self, inputs: InputImage) -> str | None:
        """Scale the transducers; name the first signal that cannot be used."""
        problem = None
        for a in AXES:
            p = scale(inputs.words[f"{a}_position"], self.lengths[a])
            self.positions[a] = p
            if p.usable:
                self.trackers[a].update(p.mm)
            elif problem is None:
                problem = f"{a} transducer: {p.quality.value} (raw {p.raw})"
        if not inputs.bits.get("air_ok", False):
            problem = problem or "air pressure low"
        return problem

    def _command(self, command: Command) -> None:
        if isinstance(command, Resume) and self.phase is Phase.HOLD:
            resumed = self.interrupted or Phase.HOME
            self.plan.appendleft(resumed)
            if resumed is not Phase.HOME:
                self.plan.appendleft(Phase.HOME)
            self.fault = None
            self._event(f"resume: home, then {resumed.name}")
            self._next_phase()
        elif isinstance(command, Stop):
            self.plan.clear()
            self.plan.append(Phase.DONE)
            self._set_phase(Phase.DONE, "stopped by the operator")
        elif isinstance(command, Target):
            # range-checked at the edge (hil.commands); the clamp keeps the cell equation's
            # pattern a degree in [0, 1] whatever calls this
            self.goal[command.axis] = min(1.0, max(0.0, command.mm / self.lengths[command.axis]))
            self._event(f"new {command.axis} target {command.mm:g} mm")
        elif isinstance(command, Fault):
            self._enter_fault(command.reason)

    def fail(self, reason: str) -> None:
        """FAULT from outside the program (the runtime caught an exception in a cycle)."""
        self._enter_fault(reason)

    def _enter_fault(self, reason: str) -> None:
        if self.phase not in (Phase.FAULT, Phase.HOLD):
            self.interrupted = self.phase if self.phase is not Phase.IDLE else None
        self.fault = reason
        self._set_phase(Phase.FAULT, f"fault: {reason}")

    def _set_phase(self, phase: Phase, why: str = "") -> None:
        self.phase = phase
        self.phase_slot = self.slot
        self._event(f"phase {phase.name}" + (f": {why}" if why else ""))
        if phase is Phase.DONE:
            self.done = True

    def _next_phase(self) -> None:
        phase = self.plan.popleft() if self.plan else Phase.DONE
        self._set_phase(phase)
        self.stroke_state = "armed"
        if phase is Phase.IMITATE:
            self._start_imitation()

    def _event(self, text: str) -> None:
        self.events.append((self.slot, text))

    def _elapsed_s(self) -> float:
        return (self.slot - self.phase_slot) * self.period

    def _safe_bits(self) -> dict[str, bool]:
        return safe_bits(self.magnet)

    @staticmethod
    def _valves(bits: dict[str, bool], axis: str, command: int) -> None:
        bits[f"{axis}_extend"] = command > 0
        bits[f"{axis}_retract"] = command < 0

    def _mm(self, axis: str) -> float:
        p = self.positions[axis]
        assert p is not None
        return p.mm

    # --- phases --------------------------------------------------------------------------

    def _run_phase(self, inputs: InputImage) -> dict[str, bool]:
        bits = self._safe_bits()
        phase = self.phase
        if phase is Phase.HOME:
            self._home(inputs, bits)
        elif phase is Phase.UNLEARN:
            self._unlearn()
        elif phase in DEMO_AXIS:
            self._demonstrate(DEMO_AXIS[phase], inputs, bits)
        elif phase is Phase.SIMULATE:
            self._simulate()
        elif phase is Phase.IMITATE:
            self._imitate(inputs, bits)
        return bits

    def _home(self, inputs: InputImage, bits: dict[str, bool]) -> None:
        home = True
        for a in AXES:
            at_min = inputs.bits[f"{a}_at_min"]
            self._valves(bits, a, 0 if at_min else -1)
            home = home and at_min and self.trackers[a].settled
        if home and inputs.bits["z_up"]:
            self._next_phase()
        elif self._elapsed_s() > HOME_LIMIT_S:
            self._enter_fault(f"homing did not finish within {HOME_LIMIT_S:g} s")

    def _pattern(self, axis: str) -> float:
        """The learning layer's input policy: clamp a usable reading into [0, 1], count it."""
        fraction = self.positions[axis].fraction  # type: ignore[union-attr]
        if fraction > 1.0 or fraction < 0.0:
            self.clamped_patterns += 1
            return min(1.0, max(0.0, fraction))
        return fraction

    def _unlearn(self) -> None:
        simulated = self.cfg.demonstration == "simulation"
        done = True
        for a in AXES:
            pattern = 0.0 if simulated else self._pattern(a)
            self.cascades[a].step(pattern)
            done = done and self.cascades[a].has_learned(pattern, self.cfg.unlearn_tolerance)
        if done:
            for a in AXES:
                self.history[a] = [list(self.cascades[a].outputs)]
                self.patterns[a] = []
            self._event("unlearned: every cell at 0")
            self._next_phase()
        elif self.slot - self.phase_slot > UNLEARN_LIMIT_CYCLES:
            self._enter_fault(f"unlearning did not reach 0 within {UNLEARN_LIMIT_CYCLES} cycles")

    def _learn(self, axis: str, pattern: float) -> list[float]:
        outputs = self.cascades[axis].step(pattern)
        self.history[axis].append(list(outputs))
        self.patterns[axis].append(pattern)
        return outputs

    def _simulate(self) -> None:
        patterns = self.cfg.simulation_patterns
        p = patterns[self.simulated]
        for a in AXES:
            self._learn(a, p)
        self.simulated += 1
        if self.simulated == len(patterns):
            self._event(f"simulated demonstration: {len(patterns)} patterns")
            self._next_phase()

    def _demonstrate(self, axis: str, inputs: InputImage, bits: dict[str, bool]) -> None:
        plus = inputs.bits[f"joystick_{axis}_plus"]
        minus = inputs.bits[f"joystick_{axis}_minus"]
        self._valves(bits, axis, (1 if plus else 0) - (1 if minus else 0))
        tracker = self.trackers[axis]
        p = self.positions[axis]
        assert p is not None
        at_min = inputs.bits[f"{axis}_at_min"]
        if self.stroke_state == "armed" and plus:
            self.stroke_state = "out"
        elif self.stroke_state == "out" and not plus and not minus and tracker.settled:
            if at_min:  # let go before the axis left home: no stroke
                self.stroke_state = "armed"
            elif p.fraction < STROKE_MIN_FRACTION:
                self.aborted_strokes += 1
                self._event(f"{axis} stroke ended at {p.mm:.1f} mm: aborted, not learned")
            else:
                self._take_stroke(axis, p)
            self.stroke_state = "back"
        elif self.stroke_state == "back" and at_min:
            self.stroke_state = "armed"
        if self.phase is Phase.DEMO_X or self.phase is Phase.DEMO_Y:
            number = len(self.patterns[axis])
            if number >= self.cfg.max_strokes and self.stroke_state == "armed":
                self._enter_fault(f"{axis} not trained after {number} strokes")

    def _take_stroke(self, axis: str, p: Position) -> None:
        pattern = self._pattern(axis)
        outputs = self._learn(axis, pattern)
        number = len(self.patterns[axis])
        self.strokes.append(Stroke(axis, number, p.raw, p.mm, p.fraction, pattern,
                                   pattern != p.fraction, list(outputs)))
        self._event(f"{axis} stroke {number}: {p.mm:.1f} mm -> pattern {pattern:.4f}, "
                    f"cells {', '.join(f'{v:.4f}' for v in outputs)}")
        if self.cascades[axis].has_learned(pattern, self.cfg.learned_tolerance):
            self._event(f"{axis} trained after {number} strokes (uE_Signaled)")
            self._next_phase()

    # --- imitation -----------------------------------------------------------------------

    def learned_trajectories(self) -> list[Trajectory]:
        """All pairs of the learned states; the shorter history is padded with its last row
        (that axis has arrived and stays)."""
        rows = max(len(self.history["x"]), len(self.history["y"]))
        padded = {a: np.array(self.history[a] + [self.history[a][-1]]
                              * (rows - len(self.history[a]))) for a in AXES}
        return trajectories(padded, self.names["x"], self.names["y"])

    def selected(self) -> Trajectory:
        x_cell, y_cell = self.cfg.trajectory
        return next(t for t in self.learned_trajectories()
                    if (t.x_cell, t.y_cell) == (x_cell, y_cell))

    def _start_imitation(self) -> None:
        t = self.selected()
        states = t.states_mm(self.lengths)
        self.trajectory_states = [(float(x), float(y)) for x, y in states]
        self.imitation = Imitation(targets=list(self.trajectory_states))
        if self.cfg.imitation == "closed_loop":
            self.imitation.targets = self.trajectory_states[:1]  # the rest is computed
            self.goal = {a: self.history[a][-1][0] for a in AXES}
            index = {"x": self.names["x"].index(t.x_cell), "y": self.names["y"].index(t.y_cell)}
            self.live = {}
            for a in AXES:
                live = Cascade(self.cfg.cells, self.cfg.lf, self.cfg.compensated,
                               names=self.names[a])
                live.outputs = list(self.history[a][0])
                self.live[a] = live
            self._live_index = index
        self._event(f"imitation of ({t.x_cell}, {t.y_cell}) [{self.cfg.imitation}]: "
                    f"{len(states)} transition states")

    def _next_target(self, im: Imitation) -> tuple[float, float] | None:
        if self.cfg.imitation == "replay":
            return im.targets[im.n] if im.n < len(im.targets) else None
        # closed loop: the cell equation from the measured position towards the goal. Once a
        # step of the equation is smaller than the positioning band, the last state is the
        # goal itself (the equation's fixed point).
        limit = max(3 * len(self.trajectory_states), 40)
        band = self.cfg.band_mm
        goal = tuple(self.goal[a] * self.lengths[a] for a in AXES)
        if im.final or im.n > limit:
            return None
        target = []
        for a in AXES:
            live, i = self.live[a], self._live_index[a]
            measured = min(1.0, max(0.0, self.positions[a].fraction))  # type: ignore[union-attr]
            live.outputs[i] = measured
            live.step(self.goal[a])
            target.append(live.outputs[i] * self.lengths[a])
        if all(abs(t - self._mm(a)) <= band for t, a in zip(target, AXES, strict=True)):
            im.final = True
            return (goal[0], goal[1])
        return (target[0], target[1])

    def _imitate(self, inputs: InputImage, bits: dict[str, bool]) -> None:
        im = self.imitation
        assert im is not None
        im.timer += 1
        if im.step == "move":
            bits["magnet"] = True
            self._move(im, inputs, bits)
            return
        if im.step == "hold":
            self._hold(im, bits)
            return
        z_down, magnet, until, following = GRIPPER_STEPS[im.step]
        bits["z_down"], bits["magnet"] = z_down, magnet
        waited = im.timer >= max(1, round(self.cfg.z_time_s / self.period))
        done = {"z_down": inputs.bits["z_down"], "timer": waited,
                "z_up": inputs.bits["z_up"], "z_up_and_timer": inputs.bits["z_up"] and waited}
        if not done[until]:
            return
        im.step, im.timer = following, 0
        if following == "move":
            self._begin_move(im)
        elif following == "done":
            im.workpiece_mm = workpiece_mm(inputs)
            wx, wy = im.workpiece_mm
            final = im.results[-1].target_mm if im.results else (0.0, 0.0)
            self._event(f"workpiece put down at ({wx:.1f}, {wy:.1f}) mm, "
                        f"{math.hypot(wx - final[0], wy - final[1]):.1f} mm from the "
                        f"final transition state")
            self._next_phase()

    def _begin_move(self, im: Imitation) -> None:
        target = self._next_target(im)
        if target is None:
            im.step, im.timer = "hold", 0  # the last state: hold it, then put down
            return
        if self.cfg.imitation == "closed_loop":
            im.targets.append(target)
        self._target = target
        for positioner in self.positioners.values():
            positioner.new_target()
        im.timer = 0

    def _position(self, bits: dict[str, bool]) -> bool:
        """Drive both axes towards the current target; True once both stand in the band."""
        arrived = True
        for k, a in enumerate(AXES):
            positioner = self.positioners[a]
            self._valves(bits, a, positioner.step(self._target[k], self.trackers[a]))
            arrived = arrived and positioner.arrived
        return arrived

    def _hold(self, im: Imitation, bits: dict[str, bool]) -> None:
        """Keep the final state (a pneumatic axis can creep after it stopped) until it has stood
        in the band for ``z_time_ms`` in a row, then put the workpiece down."""
        bits["magnet"] = True
        im.still = im.still + 1 if self._position(bits) else 0
        if (im.still * self.period >= self.cfg.z_time_s
                or im.timer * self.period > self.cfg.move_timeout_s):
            im.step, im.timer = "place", 0

    def _move(self, im: Imitation, inputs: InputImage, bits: dict[str, bool]) -> None:
        cfg = self.cfg
        target = self._target
        arrived = self._position(bits)
        timed_out = im.timer * self.period > cfg.move_timeout_s
        if arrived or timed_out:
            reached = (self._mm("x"), self._mm("y"))
            im.results.append(StateResult(im.n, target, reached, workpiece_mm(inputs),
                                          timed_out))
            im.n += 1
            self._valves(bits, "x", 0)
            self._valves(bits, "y", 0)
            self._begin_move(im)

    # --- reporting ----------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The program state the journal keeps each cycle (JSON types only)."""
        im = self.imitation
        return {
            "phase": self.phase.name,
            "x": list(self.cascades["x"].outputs),
            "y": list(self.cascades["y"].outputs),
            "stroke": self.stroke_state,
            "imitation": None if im is None else [im.step, im.n],
            "fault": self.fault,
        }

    def summary(self) -> dict[str, Any]:
        im = self.imitation
        trajs = self.learned_trajectories() if self.history["x"] else []
        classes = classify(trajs) if trajs else {}
        return {
            "phase": self.phase.name,
            "fault": self.fault,
            "history": self.history,
            "patterns": self.patterns,
            "strokes": [asdict(s) for s in self.strokes],
            "aborted_strokes": self.aborted_strokes,
            "clamped_patterns": self.clamped_patterns,
            "classes": classes,
            "trajectory": list(self.cfg.trajectory),
            "imitation_mode": self.cfg.imitation,
            "transition_states_mm": self.trajectory_states,
            "imitation": [] if im is None else [
                {"n": r.n, "target_mm": list(r.target_mm), "reached_mm": list(r.reached_mm),
                 "error_mm": list(r.error_mm), "distance_mm": r.distance_mm,
                 "workpiece_mm": list(r.workpiece_mm),
                 "workpiece_error_mm": [r.workpiece_mm[0] - r.target_mm[0],
                                        r.workpiece_mm[1] - r.target_mm[1]],
                 "timed_out": r.timed_out} for r in im.results],
            "workpiece_mm": None if im is None or im.workpiece_mm is None
            else list(im.workpiece_mm),
        }
