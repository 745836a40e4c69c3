"""``make mutation``: mutmut over the modules whose mistakes cost most, with a floor per module.

Why a driver and not ``mutmut run`` alone: mutmut (3.10) has one configuration per project, one
test selection for every module and a summary for the whole run. This runs it once per group of
modules (``GROUPS``) with that group's own unit tests, its own mutants folder
(``mutants/GROUP``) and, where only part of a file decides safety, only the functions named
(``Module.functions``); then it prints the killed share of each module and every surviving
mutant with its diff, and exits 1 naming each module under its floor (``FLOOR`` of the mutants
killed, those listed as equivalent in ``tests/mutation/equivalent.txt`` not counted).

mutmut is always run with one child process (``--max-children 1``): the machine is shared.
Its configuration is read from ``[tool.mutmut]`` of pyproject.toml, and this replaces the few
keys a group sets (``mutmut.configuration._config_reader``: the pinned version's, see the dev
extra). ``python -m hil_tools.mutation --group ipan`` runs one group; ``--report`` reports the
last results without running anything.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
EQUIVALENT = REPO / "tests" / "mutation" / "equivalent.txt"
MUTANTS = Path("mutants")
FLOOR = 0.90
KILLED = {1, 3, 24, -24, 36, 152, 255}
"""mutmut's exit codes of a mutant the tests noticed: a test failed (1; 3, an internal error of
pytest), or the tests ran out of time (the timeouts: a mutant that hangs is seen)."""
SURVIVED = 0
SEP = "ǁ"
"""mutmut's separator of class and method in a mutant's name (``xǁClassǁmethod__mutmut_3``)."""


@dataclass(frozen=True)
class Module:
    """A file mutated; ``functions`` the only ones counted where part of it decides safety
    (``name`` or ``Class.method``; empty: all of it). ``generates``: the module writes source
    text for another machine (``plc_programs``): a survivor that changes that text only in
    its comments or in the case of letters is counted as such, not as a survivor."""

    path: str
    functions: tuple[str, ...] = ()
    generates: bool = False

    @property
    def name(self) -> str:
        return self.path.removesuffix(".py").replace("/", ".")

    def patterns(self) -> list[str]:
        """The names of this module's mutants, as mutmut's patterns."""
        if not self.functions:
            return [f"{self.name}.*"]
        return [f"{self.name}.{mangled(f)}__mutmut_*" for f in self.functions]

    def owns(self, mutant: str) -> bool:
        if not self.functions:
            return mutant.startswith(f"{self.name}.")
        return any(mutant.startswith(f"{self.name}.{mangled(f)}__mutmut_")
                   for f in self.functions)


def mangled(function: str) -> str:
    cls, dot, name = function.rpartition(".")
    return f"x{SEP}{cls}{SEP}{name}" if dot else f"x_{name}"


@dataclass(frozen=True)
class Group:
    """Modules mutated together, and the unit tests that exercise them (mutmut runs, for each
    mutant, those of them that call its function)."""

    name: str
    modules: tuple[Module, ...]
    tests: tuple[str, ...]

    def settings(self) -> dict[str, Any]:
        """The keys of ``[tool.mutmut]`` this group replaces."""
        return {"mutants_dir": str(MUTANTS / self.name),
                "only_mutate": [m.path for m in self.modules],
                "pytest_add_cli_args_test_selection": list(self.tests)}


GROUPS = (
    Group("ipan", (Module("hil/ipan/pal.py"), Module("hil/ipan/cell.py"),
                   Module("hil/ipan/block.py"), Module("hil/ipan/network.py")),
          ("tests/test_pal.py", "tests/test_cell.py", "tests/test_block.py",
           "tests/test_net.py")),
    Group("station", (Module("hil/station/contract.py"),
                      Module("hil/station/image.py", ("reading", "unusable"))),
          ("tests/test_safe_state.py", "tests/test_station.py", "tests/test_device.py")),
    Group("loop", (Module("hil/loop/watchdog.py"), Module("hil/loop/schedule.py"),
                   Module("hil/loop/stats.py", ("StageSpan.host_s", "StageTimes.settle",
                                                "StageTimes.spans",
                                                "StageTimes.overrun", "_queued"))),
          ("tests/test_cycle.py", "tests/test_runtime.py")),
    Group("hmi", (Module("hil/cli/hmi/door.py"), Module("hil/cli/hmi/users.py"),
                  Module("hil/cli/hmi/login.py")),
          ("tests/test_hmi_users.py", "tests/test_hmi_door_checks.py")),
    Group("plc", (Module("hil/plc/bridge.py", generates=True),),
          ("tests/test_plc_bridge.py", "tests/test_plc_matiec.py")),
    Group("config", (Module("hil/config/kit.py"), Module("hil/config/tables.py"),
                     Module("hil/config/profile.py", (
                         "Profile.section", "Profile.require", "from_document", "_in_use",
                         "_unknown_keys", "_project", "_validate", "_raise_problems"))),
          ("tests/test_profile_checks.py", "tests/test_profile.py", "tests/test_access.py")),
)


# --- running mutmut -------------------------------------------------------------------------


def run_mutmut(group: Group, children: int = 1, resume: bool = False) -> int:
    """mutmut's ``run`` in this process with the group's settings (a child of ``run_group``).
    Named, mutmut runs every mutant again; ``resume``: only those without a result yet (an
    interrupted run goes on; results made before a test changed stay as they were)."""
    import mutmut.configuration as configuration

    read_project = configuration._config_reader
    settings = group.settings()

    def reader() -> Callable[[str, Any], Any]:
        project = read_project()
        return lambda key, default: settings[key] if key in settings else project(key, default)

    configuration._config_reader = reader
    from mutmut.__main__ import cli

    patterns = [p for m in group.modules for p in m.patterns()]
    try:
        cli(["run", "--max-children", str(children), *([] if resume else patterns)],
            standalone_mode=False)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    write_results(group)
    return 0


# --- generated text: the same program, other comments ---------------------------------------

COMMENT = re.compile(r"\(\*.*?\*\)|<documentation>.*?</documentation>", re.DOTALL)
"""A comment of the generated Structured Text (``hil.plc.st``: one a line, never nested), or
of the PLCopen XML (a ``documentation`` element: the same comments, as XHTML)."""


def plc_programs() -> list[str]:
    """The PLC side of every shipped profile that has one, in both dialects and as PLCopen
    XML: what ``hil export plc`` writes (imported here, after mutmut's run, this is the mutated
    ``hil``)."""
    from hil import plc
    from hil.config import profile as profile_mod
    from hil.plc import plcopen_xml
    from hil.plc.st import Writer

    texts = []
    for path in sorted(profile_mod.PROFILE_DIR.glob("*.toml")):
        profile = profile_mod.load(path)
        if plc.has_bridge(profile):
            for dialect in ("iec", "scl"):
                sources = plc.sources(profile, plc.ExportOptions(dialect))
                texts.append("\n".join(Writer(dialect).source(s) for s in sources))
                if dialect == "iec":
                    texts.append(plcopen_xml.project(sources, profile.station, path.name))
    return texts


def program_only(texts: list[str]) -> list[str]:
    """Without comments, with single spaces, and in one case: IEC 61131-3 takes no account of
    layout nor of the case of letters in names and keywords (MatIEC's C names every one in
    capitals). The one quoted text, S7 attributes' 'TRUE' and 'FALSE', is the writer's
    (``hil.plc.st``, not mutated in this group): no mutant changes its case alone."""
    return [" ".join(COMMENT.sub("", t).split()).casefold() for t in texts]


def same_program(mutants: Sequence[str]) -> set[str]:
    """Those of ``mutants`` that change the generated text, but only in comments or in case:
    the PLC program they make is the one the unmutated module makes. (A mutant that leaves the
    text as it was is a survivor like any other: it may be in a check that only a bad profile
    reaches.)"""
    from mutmut.mutation.trampoline import set_mutant_under_test

    from hil.plc import bridge

    if MUTANTS.name not in Path(bridge.__file__).parts:  # the oracle must see the mutants
        raise RuntimeError(f"hil.plc.bridge is imported from {bridge.__file__}, not mutants/")
    set_mutant_under_test("")
    original = plc_programs()
    found = set()
    for mutant in mutants:
        set_mutant_under_test(mutant)
        try:
            texts = plc_programs()
        except Exception:  # the mutant breaks the generator: not the same program
            continue
        finally:
            set_mutant_under_test("")
        if texts != original and program_only(texts) == program_only(original):
            found.add(mutant)
    return found


def write_results(group: Group) -> None:
    """Each mutant's exit code, and each survivor's diff, into ``mutants/GROUP/results.json``
    (read by the parent, which has no mutmut configuration of the group)."""
    from mutmut.mutation.data import SourceFileMutationData
    from mutmut.mutation.diff_apply import get_diff_for_mutant

    results: dict[str, dict[str, Any]] = {}
    for module in group.modules:
        data = SourceFileMutationData(path=Path(module.path))
        data.load()
        owned = {m: code for m, code in data.exit_code_by_key.items() if module.owns(m)}
        text_only = same_program([m for m, code in owned.items() if code == SURVIVED]) \
            if module.generates else set()
        for mutant, code in owned.items():
            entry: dict[str, Any] = {"code": code}
            if code not in KILLED:
                entry["diff"] = get_diff_for_mutant(mutant, path=module.path)
            if mutant in text_only:
                entry["same_program"] = True
            results[mutant] = entry
    (MUTANTS / group.name / "results.json").write_text(json.dumps(results, indent=1))


def run_group(group: Group, children: int = 1, resume: bool = False) -> float:
    """mutmut over one group in a child process (its output in ``mutants/GROUP.log``); the
    seconds it took."""
    MUTANTS.mkdir(exist_ok=True)
    log = MUTANTS / f"{group.name}.log"
    started = time.monotonic()
    print(f"mutation: {group.name} ({', '.join(m.path for m in group.modules)}) ...",
          flush=True)
    # CI: a tool a test needs that is missing fails the test instead of skipping it (a
    # skipped test passes, and every mutant behind it would survive unseen); MatIEC's iec2c
    # on the PATH: the tests run in mutants/GROUP, where .cache/matiec is not
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "CI": "1",
           "PATH": f"{REPO / '.cache' / 'matiec' / 'bin'}{os.pathsep}{os.environ['PATH']}"}
    with log.open("w") as out:
        code = subprocess.run([sys.executable, "-m", "hil_tools.mutation", "--mutmut",
                               group.name, "--children", str(children),
                               *(["--resume"] if resume else [])],
                              stdout=out, stderr=subprocess.STDOUT, env=env).returncode
    seconds = time.monotonic() - started
    (MUTANTS / f"{group.name}.run.json").write_text(json.dumps(
        {"seconds": round(seconds), "children": children, "resumed": resume}))
    if code:
        tail = log.read_text(errors="replace").replace("\r", "\n").splitlines()[-15:]
        raise SystemExit(f"mutation: mutmut failed on {group.name} (exit {code}; "
                         f"{log}):\n" + "\n".join(tail))
    print(f"mutation: {group.name} done in {seconds:.0f} s", flush=True)
    return seconds


# --- equivalents and the report ---------------------------------------------------------------


@dataclass(frozen=True)
class Equivalent:
    mutant: str
    text: str
    """The mutated line as the diff shows it (stripped): a listing that no longer matches the
    mutant of that name (its function changed) excuses nothing."""
    why: str
    line: int


def read_equivalents(path: Path = EQUIVALENT) -> dict[str, Equivalent]:
    """``MUTANT | mutated line | why`` a line; ``#`` comments and blank lines skipped."""
    found: dict[str, Equivalent] = {}
    if not path.exists():
        return found
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = [p.strip() for p in line.split(" | ", 2)]
        if len(parts) != 3 or not all(parts):
            raise SystemExit(f"{path}:{number}: expected MUTANT | mutated line | why")
        if parts[0] in found:
            raise SystemExit(f"{path}:{number}: {parts[0]} listed twice")
        found[parts[0]] = Equivalent(parts[0], parts[1], parts[2], number)
    return found


def added_lines(diff: str) -> list[str]:
    return [line[1:].strip() for line in diff.splitlines()
            if line.startswith("+") and not line.startswith("+++")]


@dataclass
class Tally:
    module: Module
    mutants: int = 0
    killed: int = 0
    equivalent: int = 0
    same_program: int = 0
    """Generated text changed in comments or case only (``Module.generates``)."""
    survivors: list[tuple[str, str, str]] = field(default_factory=list)
    """(mutant, status, diff) of each not killed and not listed."""

    @property
    def share(self) -> float:
        counted = self.mutants - self.equivalent - self.same_program
        return self.killed / counted if counted else 1.0


STATUS = {0: "survived", 33: "no tests", 5: "no tests", 34: "skipped", 35: "suspicious",
          -11: "segfault", -9: "segfault"}


def tally(groups: Sequence[Group], equivalents: dict[str, Equivalent]
          ) -> tuple[list[Tally], list[str]]:
    """Each module's counts, and the problems of the equivalents' list (a listed mutant killed,
    gone, or no longer the one described)."""
    tallies: list[Tally] = []
    problems: list[str] = []
    seen: set[str] = set()
    for group in groups:
        path = MUTANTS / group.name / "results.json"
        if not path.exists():
            raise SystemExit(f"mutation: no results of {group.name} ({path}): run it first")
        results: dict[str, dict[str, Any]] = json.loads(path.read_text())
        for module in group.modules:
            t = Tally(module)
            for mutant, entry in sorted(results.items(), key=lambda kv: natural(kv[0])):
                if not module.owns(mutant):
                    continue
                seen.add(mutant)
                t.mutants += 1
                code = entry["code"]
                listed = equivalents.get(mutant)
                if code in KILLED:
                    t.killed += 1
                    if listed is not None:
                        problems.append(f"{EQUIVALENT.name}:{listed.line}: {mutant} is listed "
                                        "as equivalent but a test kills it")
                    continue
                diff = entry.get("diff", "")
                if entry.get("same_program"):
                    t.same_program += 1
                    continue
                if listed is not None and listed.text in added_lines(diff):
                    t.equivalent += 1
                    continue
                if listed is not None:
                    problems.append(f"{EQUIVALENT.name}:{listed.line}: {mutant} is no longer "
                                    f"'{listed.text}' (its function changed): look at it again")
                t.survivors.append((mutant, STATUS.get(code, f"exit {code}"), diff))
            tallies.append(t)
    ran = {m.name for g in groups for m in g.modules}
    for mutant, listed in equivalents.items():
        if mutant not in seen and mutant.rpartition(".x")[0] in ran:
            problems.append(f"{EQUIVALENT.name}:{listed.line}: {mutant} is no mutant of this "
                            "run (its function changed): look at it again")
    return tallies, problems


def natural(mutant: str) -> tuple[str, int]:
    head, _, number = mutant.rpartition("__mutmut_")
    return head, int(number) if number.isdigit() else 0


def report(tallies: Sequence[Tally], problems: Sequence[str]) -> list[str]:
    """Prints the survivors and the table; returns the modules under their floor."""
    for t in tallies:
        for mutant, status, diff in t.survivors:
            print(f"\n--- {mutant}: {status}")
            print("\n".join(line for line in diff.splitlines()
                            if not line.startswith(("---", "+++"))).strip("\n"))
    print("\n| module | mutants | killed | equivalent listed | comments or case only "
          "| killed share |")
    print("|---|---:|---:|---:|---:|---:|")
    for t in tallies:
        print(f"| `{t.module.path}`{' (part)' if t.module.functions else ''} | {t.mutants} | "
              f"{t.killed} | {t.equivalent} | {t.same_program if t.module.generates else '-'} "
              f"| {100 * t.share:.1f} % |")
    for problem in problems:
        print(f"mutation: {problem}")
    return [t.module.path for t in tallies if t.share < FLOOR]


def summary(groups: Sequence[Group], tallies: Sequence[Tally]) -> dict[str, Any]:
    """The figures the documentation keeps (``--json``): each module's counts and share, the
    floor, and each group's last run (seconds, mutants tested at once, resumed or whole)."""
    def last_run(group: Group) -> dict[str, Any]:
        path = MUTANTS / f"{group.name}.run.json"
        return json.loads(path.read_text()) if path.exists() else {"seconds": None}

    return {"floor": FLOOR, "mutmut": version("mutmut"),
            "groups": {g.name: {**last_run(g), "tests": list(g.tests)} for g in groups},
            "modules": {t.module.path: {"part": list(t.module.functions), "mutants": t.mutants,
                                        "killed": t.killed, "equivalent": t.equivalent,
                                        "same_program": t.same_program,
                                        "survived": len(t.survivors), "share": t.share,
                                        "met": t.share >= FLOOR} for t in tallies}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil_tools.mutation",
                                     description=__doc__.split("\n\n")[0])
    names = [g.name for g in GROUPS]
    parser.add_argument("--group", action="append", choices=names,
                        help="run only this group (repeatable); default: all")
    parser.add_argument("--report", action="store_true",
                        help="report the last results, run nothing")
    parser.add_argument("--json", action="store_true",
                        help="print the figures as JSON (the report goes to stderr)")
    parser.add_argument("--children", type=int, default=1,
                        help="mutants tested at once (default 1: the machine is shared)")
    parser.add_argument("--resume", action="store_true",
                        help="test only the mutants without a result (an interrupted run)")
    parser.add_argument("--mutmut", choices=names, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    os.chdir(REPO)
    if args.mutmut:
        return run_mutmut(next(g for g in GROUPS if g.name == args.mutmut), args.children,
                          args.resume)
    groups = [g for g in GROUPS if not args.group or g.name in args.group]
    started = time.monotonic()
    if not args.report:
        for group in groups:
            run_group(group, args.children, args.resume)
    tallies, problems = tally(groups, read_equivalents())
    with contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext():
        under = report(tallies, problems)
        if not args.report:
            print(f"mutation: {len(groups)} groups in {time.monotonic() - started:.0f} s")
    if args.json:
        print(json.dumps(summary(groups, tallies), indent=1))
    for path in under:
        print(f"mutation: {path} is under its floor of {FLOOR:.0%} killed", file=sys.stderr)
    return 1 if under or problems else 0


if __name__ == "__main__":
    sys.exit(main())
