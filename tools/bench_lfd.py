"""``hil bench lfd``: IPANnet replay, IPANnet closed loop and a DMP on the same four tests.

All in virtual time on the in-process station, through the product's own interfaces: the
profile's ``[plant]`` (start positions, ``[[plant.push]]``), operator commands through the
inbox (``target x=600``), the program's imitation with the same ``hil.axis.Positioner`` and
on/off valves. For each plant seed the station first learns by teleoperation; the three
controllers then imitate that one learned trajectory (``Program(profile, taught)``: HOME, then
IMITATE), the DMP (``hil_tools.lfd_compare``, the optional extra ``compare``) fitted to the
same learned states over the time replay took.

The tests: ``reproduction`` (no disturbance), ``push`` (+60 mm in Y at 40 % of the
controller's own undisturbed motion), ``goal`` (``target x=600`` and ``target y=450`` at 50 %),
``start`` (carriage and workpiece at (100, 50) mm, no HOME: the pick is where it stands).

Figures per controller and test, each as the median over seeds with its spread (min, max):
``max_state_error_mm`` / ``rms_state_error_mm`` (the workpiece at each state against the learned
state of the same number, the larger of the two axes' errors, as the project's 5.2 mm bound is
per axis), ``path_error_max_mm`` (the sampled workpiece path's largest distance
from the polyline through the learned states), ``time_s`` (first move to last state),
``recovery_s`` (push: from the push until the path stays within ``RECOVERED_MM`` of the path
the controller took undisturbed), ``final_error_mm`` (put-down
against the goal: the learned end state, or (600, 450)), ``workspace_violations`` (targets and
path samples outside 0..700 x 0..500 mm). A difference smaller than the spread is no
difference.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hil_tools import lfd_compare
from hil_tools.virtual import simulate

from hil import profile as profile_mod
from hil.lfd import Program
from hil.lfd.shared import Taught
from hil.lfd.targets import State, TargetStrategy

CONTROLLERS = ("replay", "closed_loop", "dmp")
TESTS = ("reproduction", "push", "goal", "start")
PUSH = {"at": 0.4, "y_mm": 60.0}
GOAL = {"at": 0.5, "x": 600.0, "y": 450.0}
START_MM = (100.0, 50.0)
RECOVERED_MM = 5.0
METRICS = ("max_state_error_mm", "rms_state_error_mm", "path_error_max_mm", "time_s",
           "recovery_s", "final_error_mm", "workspace_violations")


def learn(seed: int) -> tuple[Taught, list[State]]:
    """The teleoperated demonstration and learning on this plant seed."""
    program = simulate(profile_mod.load(overrides=[f"plant.seed={seed}"]))
    if not program.completed:
        raise RuntimeError(f"seed {seed}: the learning run ended in {program.phase.name}: "
                           f"{program.fault}")
    learning = program.learning
    taught = Taught("bench", {a: [list(r) for r in learning.history[a]] for a in learning.history},
                    {a: list(p) for a, p in learning.patterns.items()})
    return taught, list(program.trajectory_states)


def overrides(controller: str, test: str, seed: int, push_at_s: float | None) -> list[str]:
    mode = "closed_loop" if controller == "closed_loop" else "replay"
    result = [f"plant.seed={seed}", f'lfd.imitation="{mode}"']
    if test == "start":
        result += [f"plant.carriage_start_mm={list(START_MM)}",
                   f"plant.workpiece_start_mm={list(START_MM)}",
                   "lfd.home_before_imitation=false"]
    if test == "push" and push_at_s is not None:
        result.append(f"plant.push=[{{at_s = {push_at_s}, y_mm = {PUSH['y_mm']}}}]")
    return result


def motion(summary: dict[str, Any]) -> tuple[float, float]:
    states = summary["imitation"]
    return (states[0]["start_s"], states[-1]["end_s"]) if states else (math.nan, math.nan)


def distance_to_polyline(point: State, line: list[State]) -> float:
    best = math.inf
    for (ax, ay), (bx, by) in itertools.pairwise(line):
        dx, dy = bx - ax, by - ay
        span = dx * dx + dy * dy
        t = 0.0 if span == 0 else max(0.0, min(1.0, ((point[0] - ax) * dx
                                                      + (point[1] - ay) * dy) / span))
        best = min(best, math.hypot(point[0] - ax - t * dx, point[1] - ay - t * dy))
    return best


def position_at(path: list[list[float]], t: float) -> State | None:
    """The sampled path at time ``t`` (linear between samples)."""
    for (t0, x0, y0), (t1, x1, y1) in itertools.pairwise(path):
        if t0 <= t <= t1:
            f = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            return (x0 + f * (x1 - x0), y0 + f * (y1 - y0))
    return None


def recovery(pushed: dict[str, Any], undisturbed: dict[str, Any], push_at_s: float) -> float:
    """Seconds from the push until the workpiece stays within ``RECOVERED_MM`` of the path it
    took undisturbed (as a curve: a pushed run that is back on the path but later is back);
    NaN if it never does before the last state."""
    curve = [(x, y) for _, x, y in undisturbed["path_mm"]]
    last_off = None
    for t, x, y in pushed["path_mm"]:
        if t >= push_at_s and distance_to_polyline((x, y), curve) > RECOVERED_MM:
            last_off = t
    if last_off is None:
        return 0.0
    return last_off - push_at_s if last_off < motion(pushed)[1] else math.nan


def figures(summary: dict[str, Any], program: Program, learned: list[State], goal: State,
            lengths: dict[str, float]) -> dict[str, float]:
    results = summary["imitation"]
    errors = [max(abs(r["workpiece_mm"][0] - learned[r["n"]][0]),
                  abs(r["workpiece_mm"][1] - learned[r["n"]][1]))
              for r in results if r["workpiece_mm"] is not None and r["n"] < len(learned)]
    path = [(x, y) for _, x, y in summary["path_mm"]]
    targets = program.imitation.targets if program.imitation is not None else []

    def outside(p: State) -> bool:
        return not (0 <= p[0] <= lengths["x"] and 0 <= p[1] <= lengths["y"])

    final = summary["workpiece_mm"]
    start, end = motion(summary)
    return {
        "completed": float(program.completed),
        "max_state_error_mm": max(errors) if errors else math.nan,
        "rms_state_error_mm": math.sqrt(sum(e * e for e in errors) / len(errors))
        if errors else math.nan,
        "path_error_max_mm": max((distance_to_polyline(p, learned) for p in path),
                                 default=math.nan),
        "time_s": end - start,
        "final_error_mm": math.hypot(final[0] - goal[0], final[1] - goal[1])
        if final is not None and program.completed else math.nan,
        "workspace_violations": float(sum(map(outside, targets)) + sum(map(outside, path))),
    }


@dataclass
class SeedResult:
    learned: list[State]
    figures: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    """controller -> test -> figure -> value"""
    paths: dict[str, dict[str, list[list[float]]]] = field(default_factory=dict)
    """controller -> test -> the sampled workpiece path (t, x, y)"""


def one_seed(seed: int, dmp: bool) -> SeedResult:
    taught, learned = learn(seed)
    result = SeedResult(learned)
    for controller in CONTROLLERS:
        if controller == "dmp" and not dmp:
            continue
        result.figures[controller], result.paths[controller] = {}, {}
        undisturbed: dict[str, Any] | None = None
        for test in TESTS:
            span = motion(undisturbed) if undisturbed is not None else (math.nan, math.nan)
            push_at = span[0] + PUSH["at"] * (span[1] - span[0]) if test == "push" else None
            goal_at = span[0] + GOAL["at"] * (span[1] - span[0]) if test == "goal" else None
            p = profile_mod.load(overrides=overrides(controller, test, seed, push_at))
            strategy = None
            if controller == "dmp":
                duration = result.figures["replay"]["reproduction"]["time_s"]
                strategy = dmp_maker(duration, p.axes)
            program = simulate(p, taught, strategy, goal_at,
                               [f"target x={GOAL['x']}".encode(),
                                f"target y={GOAL['y']}".encode()])
            summary = program.summary()
            goal = (GOAL["x"], GOAL["y"]) if test == "goal" else learned[-1]
            row = figures(summary, program, learned, goal, p.axes)
            if test == "push" and push_at is not None and undisturbed is not None:
                row["recovery_s"] = recovery(summary, undisturbed, push_at)
            result.figures[controller][test] = row
            result.paths[controller][test] = summary["path_mm"]
            if test == "reproduction":
                undisturbed = summary
    return result


def dmp_maker(duration_s: float, lengths: dict[str, float]
              ) -> Callable[[list[State]], TargetStrategy]:
    return lambda states: lfd_compare.DmpStrategy(states, duration_s, lengths)


def aggregate(per_seed: list[SeedResult]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for controller in per_seed[0].figures:
        out[controller] = {}
        for test in TESTS:
            rows = [s.figures[controller][test] for s in per_seed]
            cell: dict[str, Any] = {}
            for metric in (*METRICS, "completed"):
                if metric == "recovery_s" and test != "push":
                    continue
                values = [r[metric] for r in rows if metric in r and not math.isnan(r[metric])]
                cell[metric] = {"median": statistics.median(values) if values else None,
                                "min": min(values) if values else None,
                                "max": max(values) if values else None,
                                "seeds": len(values)}
            out[controller][test] = cell
    return out


def fmt(cell: dict[str, Any] | None) -> str:
    if not cell or cell["median"] is None:
        return "-"
    if cell["min"] == cell["max"]:
        return f"{cell['median']:.1f}"
    return f"{cell['median']:.1f} ({cell['min']:.1f}-{cell['max']:.1f})"


def print_table(report: dict[str, Any]) -> None:
    heads = ["controller", "test", "state max", "state rms", "path max", "time s", "recovery s",
             "final", "outside", "completed"]
    print("median (min-max) over seeds " + ", ".join(map(str, report["seeds"]))
          + "; errors in mm")
    print(" | ".join(heads))
    for controller in CONTROLLERS:
        if controller not in report["results"]:
            print(f"{controller} | skipped: {report['dmp_skipped']}")
            continue
        for test in TESTS:
            c = report["results"][controller][test]
            print(" | ".join([controller, test, *(fmt(c.get(m)) for m in METRICS),
                              fmt(c.get("completed"))]))


def draw(path: Path, first: SeedResult) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for ax, test in zip(axes.flat, TESTS, strict=True):
        ax.plot([x for x, _ in first.learned], [y for _, y in first.learned], "ko", ms=4,
                label="learned states")
        for controller, paths in first.paths.items():
            samples = paths.get(test, [])
            ax.plot([x for _, x, _ in samples], [y for _, _, y in samples], label=controller,
                    lw=1.2)
        if test == "goal":
            ax.plot([GOAL["x"]], [GOAL["y"]], "r*", ms=10, label="moved goal")
        ax.set_title(test)
        ax.set_xlim(-10, 710)
        ax.set_ylim(-10, 510)
        ax.set_xlabel("x mm")
        ax.set_ylabel("y mm")
        ax.legend(fontsize=7)
    fig.suptitle("Workpiece paths (first seed): IPANnet replay, closed loop, DMP")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> int:
    seeds = [1] if args.quick else [1, 2, 3]
    missing = lfd_compare.available()
    per_seed = [one_seed(seed, missing is None) for seed in seeds]
    results = aggregate(per_seed)
    report: dict[str, Any] = {"seeds": seeds, "results": results, "dmp_skipped": missing}
    out = Path(args.out) if getattr(args, "out", None) else Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    picture = draw(out / "lfd.png", per_seed[0])
    if args.json:
        print(json.dumps({**results, "seeds": seeds, "dmp_skipped": missing,
                          "figure": str(picture)}, sort_keys=True))
    else:
        print_table(report)
        print(f"wrote {picture}")
    return 0
