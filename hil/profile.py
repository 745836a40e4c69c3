"""Station profiles: one TOML file says everything about a station, validated with named errors.

A profile is read once, overrides (``--set key.path=value``) are applied to the parsed document
before validation, and the result is a tree of frozen dataclasses. Every error names the file,
the dotted key and what is wrong with the value; unknown keys are errors too, so a typo never
silently falls back to a default.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hil.errors import UserError

PROFILE_DIR = Path(__file__).resolve().parent.parent / "profiles"
DEFAULT_PROFILE = PROFILE_DIR / "gantry-emulated.toml"

REQUIRED_SIGNALS = {
    "discrete_inputs": ("joystick_x_plus", "joystick_x_minus", "joystick_y_plus",
                        "joystick_y_minus", "x_at_min", "x_at_max", "y_at_min", "y_at_max",
                        "z_up", "z_down", "air_ok"),
    "coils": ("x_extend", "x_retract", "y_extend", "y_retract", "z_down", "magnet"),
    "input_registers": ("x_position", "y_position"),
    "holding_registers": ("status", "heartbeat", "lfd_phase", "watchdog_trips",
                          "workpiece_x", "workpiece_y", "workpiece_held", "fault_inject",
                          "requests", "exceptions"),
}


class ProfileError(UserError):
    """A profile that cannot be used; the message names file, key and problem."""


@dataclass(frozen=True)
class CycleConfig:
    period_s: float
    spin_s: float
    max_consecutive_overruns: int
    max_cycle_s: float
    io_fault_after_s: float
    """How long the device may fail before the process faults (valves are safe meanwhile)."""


@dataclass(frozen=True)
class ModbusConfig:
    host: str
    port: int
    unit_id: int
    timeout_s: float
    reconnect_delay_s: float
    reconnect_delay_max_s: float
    io_budget_s: float
    """What one cycle's reads and writes may take, retries of a busy PLC included."""


@dataclass(frozen=True)
class CanConfig:
    """A python-can bus and the frame layouts of the station's nodes."""

    interface: str
    channel: str
    host: str
    port: int
    bitrate: int
    dbc: Path
    options: dict[str, Any]
    start_hub: bool
    stale_s: float
    feedback_stale_s: float
    transducer_period_s: float
    valve_timeout_s: float
    reconnect_delay_s: float
    reconnect_delay_max_s: float


@dataclass(frozen=True)
class IoMap:
    discrete_inputs: dict[str, int]
    coils: dict[str, int]
    input_registers: dict[str, int]
    holding_registers: dict[str, int]


@dataclass(frozen=True)
class AxisConfig:
    """One cylinder axis: usable length, transducer scaling, plant parameters."""

    length_mm: float
    stroke_mm: float
    speed_mm_s: float
    time_constant_s: float
    stop_lag_s: float
    spring_hz: float
    damping: float
    noise_mm: float


@dataclass(frozen=True)
class PlantConfig:
    seed: int
    step_s: float
    x: AxisConfig
    y: AxisConfig
    z_travel_mm: float
    z_speed_mm_s: float
    grip_radius_mm: float
    watchdog_s: float


@dataclass(frozen=True)
class TutorConfig:
    aim_sigma_mm: float
    reaction_s: float
    pause_s: float
    short_every: int
    short_mm: float


@dataclass(frozen=True)
class LfdConfig:
    cells: int
    lf: float
    compensated: bool
    demonstration: str
    simulation_patterns: tuple[float, ...]
    unlearn_tolerance: float
    learned_tolerance: float
    max_strokes: int
    trajectory: tuple[str, str]
    imitation: str
    band_mm: float
    band_hysteresis_mm: float
    pulse_below_mm: float
    min_pulse_s: float
    max_pulse_s: float
    stop_time_s: float
    settle_s: float
    move_timeout_s: float
    home_tolerance_mm: float
    z_time_s: float


@dataclass(frozen=True)
class TelemetryConfig:
    enabled: bool
    mode: str
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    rate_hz: float
    queue: int


@dataclass(frozen=True)
class Profile:
    path: Path
    station: str
    device: str
    emulator: str
    start_emulator: bool
    cycle: CycleConfig
    axes: dict[str, float]
    """Usable length of each axis in mm: the transducer's 27648 (the scaling)."""
    modbus: ModbusConfig
    can: CanConfig
    io: IoMap
    plant: PlantConfig
    tutor: TutorConfig
    lfd: LfdConfig
    telemetry: TelemetryConfig
    document: dict[str, Any] = field(repr=False)
    """The validated TOML document, overrides applied (served by the telemetry queryable)."""


class _Reader:
    """Typed access to one table of the document, recording which keys were used."""

    def __init__(self, path: Path, doc: Mapping[str, Any], prefix: str = "") -> None:
        self.path, self.doc, self.prefix = path, doc, prefix
        self.used: set[str] = set()

    def fail(self, key: str, problem: str) -> ProfileError:
        return ProfileError(f"{self.path}: key {self.prefix}{key}: {problem}")

    def _get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        if key not in self.doc:
            if default is _REQUIRED:
                raise self.fail(key, "missing")
            return default
        return self.doc[key]

    def table(self, key: str) -> _Reader:
        value = self._get(key, {})
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a table, got {value!r}")
        return _Reader(self.path, value, f"{self.prefix}{key}.")

    def number(self, key: str, default: Any = None, *, low: float = -math.inf,
               high: float = math.inf, low_open: bool = False) -> float:
        value = self._get(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            raise self.fail(key, f"expected a number, got {value!r}")
        if value < low or value > high or (low_open and value == low):
            lo = "(" if low_open else "["
            raise self.fail(key, f"{value!r} is outside {lo}{low:g}, {high:g}]")
        return float(value)

    def integer(self, key: str, default: Any = None, *, low: int = -(2**63),
                high: int = 2**63) -> int:
        value = self._get(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected a whole number, got {value!r}")
        if not low <= value <= high:
            raise self.fail(key, f"{value} is outside [{low}, {high}]")
        return value

    def boolean(self, key: str, default: Any = None) -> bool:
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {value!r}")
        return value

    def string(self, key: str, default: Any = None, *, choices: Sequence[str] = ()) -> str:
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"expected a non-empty string, got {value!r}")
        if choices and value not in choices:
            raise self.fail(key, f"{value!r} is not one of {', '.join(choices)}")
        return value

    def strings(self, key: str, default: Any = None) -> tuple[str, ...]:
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise self.fail(key, f"expected a list of strings, got {value!r}")
        return tuple(value)

    def addresses(self, key: str, required: Iterable[str]) -> dict[str, int]:
        t = self.table(key)
        result = {}
        for name in t.doc:
            result[name] = t.integer(name, low=0, high=65535)
        for name in required:
            if name not in result:
                raise t.fail(name, "missing (the program needs this signal)")
        seen: dict[int, str] = {}
        for name, address in result.items():
            if address in seen:
                raise t.fail(name, f"address {address} is already used by {seen[address]}")
            seen[address] = name
        return result

    def finish(self) -> None:
        """Unknown keys are errors: report the first one."""
        for key in self.doc:
            if key not in self.used:
                raise self.fail(key, "unknown key")


_REQUIRED = object()


def parse_override(text: str) -> tuple[list[str], Any]:
    """``key.path=value`` with value in TOML syntax (bare words are taken as strings)."""
    key, sep, value_text = text.partition("=")
    if not sep or not key.strip():
        raise ProfileError(f"override {text!r}: expected KEY.PATH=VALUE")
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text
    return key.strip().split("."), value


def apply_overrides(doc: dict[str, Any], overrides: Sequence[str]) -> None:
    for text in overrides:
        keys, value = parse_override(text)
        node = doc
        for k in keys[:-1]:
            child = node.setdefault(k, {})
            if not isinstance(child, dict):
                raise ProfileError(f"override {text!r}: {k} is not a table")
            node = child
        node[keys[-1]] = value


def load(path: Path | str = DEFAULT_PROFILE, overrides: Sequence[str] = ()) -> Profile:
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ProfileError(f"{path}: cannot read the profile: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ProfileError(f"{path}: not UTF-8 text (byte {exc.start}: "
                           f"{exc.object[exc.start:exc.start + 4].hex(' ')})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{path}: not valid TOML: {exc}") from None
    apply_overrides(doc, overrides)
    return from_document(path, doc)


def _axis(r: _Reader, key: str, length_mm: float) -> AxisConfig:
    t = r.table(key)
    axis = AxisConfig(
        length_mm=length_mm,
        stroke_mm=t.number("stroke_mm", low=1),
        speed_mm_s=t.number("speed_mm_s", low=1),
        time_constant_s=t.number("time_constant_s", low=0.001, high=5),
        stop_lag_s=t.number("stop_lag_s", 0.02, low=0, high=1),
        spring_hz=t.number("spring_hz", 4.0, low=0.1, high=100),
        damping=t.number("damping", 0.6, low=0.05, high=5),
        noise_mm=t.number("noise_mm", 0.3, low=0, high=50),
    )
    if axis.stroke_mm < axis.length_mm:
        raise t.fail("stroke_mm", f"{axis.stroke_mm:g} is shorter than the axis length "
                                  f"axes.{key}.length_mm = {axis.length_mm:g}")
    t.finish()
    return axis


CAN_INTERFACES = ("socketcand", "socketcan", "virtual", "slcan", "pcan", "kvaser", "vector",
                  "ixxat", "gs_usb", "neovi", "nican", "udp_multicast")


def _can(r: _Reader, path: Path) -> CanConfig:
    t = r.table("can")
    dbc = Path(t.string("dbc", "gantry.dbc"))
    if not dbc.is_absolute():
        dbc = (path.parent / dbc) if (path.parent / dbc).exists() else PROFILE_DIR / dbc
    options = t._get("options", {})
    if not isinstance(options, dict):
        raise t.fail("options", f"expected a table of python-can bus arguments, "
                                f"got {options!r}")
    config = CanConfig(
        interface=t.string("interface", "socketcand", choices=CAN_INTERFACES),
        channel=t.string("channel", "can0"),
        host=t.string("host", "127.0.0.1"),
        port=t.integer("port", 0, low=0, high=65535),
        bitrate=t.integer("bitrate", 500000, low=10000, high=8000000),
        dbc=dbc,
        options=dict(options),
        start_hub=t.boolean("start_hub", False),
        stale_s=t.number("stale_ms", 50, low=1) / 1000,
        feedback_stale_s=t.number("feedback_stale_ms", 100, low=1) / 1000,
        transducer_period_s=t.number("transducer_period_ms", 10, low=0.5) / 1000,
        valve_timeout_s=t.number("valve_timeout_ms", 100, low=1) / 1000,
        reconnect_delay_s=t.number("reconnect_delay_ms", 50, low=1) / 1000,
        reconnect_delay_max_s=t.number("reconnect_delay_max_ms", 1000, low=1) / 1000,
    )
    if config.reconnect_delay_max_s < config.reconnect_delay_s:
        raise t.fail("reconnect_delay_max_ms", f"{config.reconnect_delay_max_s * 1000:g} ms is "
                                               f"shorter than reconnect_delay_ms")
    if not config.dbc.is_file():
        raise t.fail("dbc", f"{config.dbc} is not a file")
    if config.stale_s <= config.transducer_period_s:
        raise t.fail("stale_ms", f"{config.stale_s * 1000:g} ms is not longer than the "
                                 f"transducer period {config.transducer_period_s * 1000:g} ms")
    t.finish()
    return config


def from_document(path: Path, doc: dict[str, Any]) -> Profile:
    r = _Reader(path, doc)
    station = r.table("station")
    name = station.string("name")
    if not all(c.isalnum() or c in "-_" for c in name):
        raise station.fail("name", f"{name!r} may hold only letters, digits, - and _")
    device = station.string("device", "modbus", choices=("modbus", "can", "sim"))
    emulator = station.string("emulator", "s7" if device != "can" else "can",
                              choices=("s7", "can"))
    start_emulator = station.boolean("start_emulator", False)
    station.finish()

    c = r.table("cycle")
    period_ms = c.number("period_ms", low=0.5, high=1000)
    cycle = CycleConfig(
        period_s=period_ms / 1000,
        spin_s=c.number("spin_us", 200, low=0, high=period_ms * 1000) / 1e6,
        max_consecutive_overruns=c.integer("max_consecutive_overruns", 5, low=1),
        max_cycle_s=c.number("max_cycle_ms", 100, low=period_ms) / 1000,
        io_fault_after_s=c.number("io_fault_after_ms", 150, low=0) / 1000,
    )
    c.finish()

    m = r.table("modbus")
    modbus = ModbusConfig(
        host=m.string("host", "127.0.0.1"),
        port=m.integer("port", 0, low=0, high=65535),
        unit_id=m.integer("unit_id", 1, low=0, high=255),
        timeout_s=m.number("timeout_ms", 3, low=0.1, high=10000) / 1000,
        reconnect_delay_s=m.number("reconnect_delay_ms", 50, low=1) / 1000,
        reconnect_delay_max_s=m.number("reconnect_delay_max_ms", 1000, low=1) / 1000,
        io_budget_s=m.number("io_budget_ms", 0.8 * period_ms, low=0.1, high=period_ms,
                             low_open=True) / 1000,
    )
    # a cycle waits at most for one timed-out read and one timed-out write: the first failing
    # request ends the read, and the write gives up at its first too
    if 2 * modbus.timeout_s > modbus.io_budget_s:
        raise m.fail("timeout_ms", f"{modbus.timeout_s * 1000:g} ms: twice that (a failed read "
                                   f"and a failed write) does not fit in the I/O budget of "
                                   f"{modbus.io_budget_s * 1000:g} ms (modbus.io_budget_ms; the "
                                   f"cycle is {period_ms:g} ms)")
    if modbus.reconnect_delay_max_s < modbus.reconnect_delay_s:
        raise m.fail("reconnect_delay_max_ms", f"{modbus.reconnect_delay_max_s * 1000:g} ms is "
                                               f"shorter than reconnect_delay_ms")
    m.finish()

    if "io" in doc or device != "can":
        io_table = r.table("io")
        io = IoMap(**{area: io_table.addresses(area, names)
                      for area, names in REQUIRED_SIGNALS.items()})
        io_table.finish()
    else:  # a CAN station has no Modbus address map; the names are what matter
        io = IoMap(**{area: {n: a for a, n in enumerate(names)}
                      for area, names in REQUIRED_SIGNALS.items()})

    can = _can(r, path)

    a = r.table("axes")
    lengths = {}
    for key in ("x", "y"):
        t = a.table(key)
        lengths[key] = t.number("length_mm", low=1)
        t.finish()
    a.finish()

    p = r.table("plant")
    plant = PlantConfig(
        seed=p.integer("seed", 1),
        step_s=p.number("step_ms", 1.0, low=0.1, high=20) / 1000,
        x=_axis(p, "x", lengths["x"]),
        y=_axis(p, "y", lengths["y"]),
        z_travel_mm=p.number("z_travel_mm", 20, low=1),
        z_speed_mm_s=p.number("z_speed_mm_s", 100, low=1),
        grip_radius_mm=p.number("grip_radius_mm", 15, low=0),
        watchdog_s=p.number("watchdog_ms", 200, low=1) / 1000,
    )
    p.finish()

    t = r.table("tutor")
    tutor = TutorConfig(
        aim_sigma_mm=t.number("aim_sigma_mm", 6, low=0),
        reaction_s=t.number("reaction_ms", 60, low=0) / 1000,
        pause_s=t.number("pause_ms", 150, low=0) / 1000,
        short_every=t.integer("short_every", 4, low=0),
        short_mm=t.number("short_mm", 25, low=0),
    )
    t.finish()

    lt = r.table("lfd")
    cells = lt.integer("cells", 4, low=1, high=64)
    x_names = [f"k2{i + 1}" for i in range(cells)]
    y_names = [f"k1{i + 1}" for i in range(cells)]
    trajectory = lt.strings("trajectory", ["k21", "k14"])
    if len(trajectory) != 2 or trajectory[0] not in x_names or trajectory[1] not in y_names:
        raise lt.fail("trajectory", f"{list(trajectory)} is not [x cell, y cell] with x in "
                                    f"{x_names[0]}..{x_names[-1]} and y in "
                                    f"{y_names[0]}..{y_names[-1]}")
    patterns = lt._get("simulation_patterns", [1.0] * 11)
    if (not isinstance(patterns, list) or not patterns
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and 0 <= v <= 1 for v in patterns)):
        raise lt.fail("simulation_patterns", f"expected a list of numbers in [0, 1], "
                                             f"got {patterns!r}")
    lfd = LfdConfig(
        cells=cells,
        lf=lt.number("lf", 1.0, low=0, high=1, low_open=True),
        compensated=lt.boolean("compensated", False),
        demonstration=lt.string("demonstration", "teleoperation",
                                choices=("teleoperation", "simulation")),
        simulation_patterns=tuple(float(v) for v in patterns),
        unlearn_tolerance=lt.number("unlearn_tolerance", 0.001, low=0, high=0.5,
                                    low_open=True),
        learned_tolerance=lt.number("learned_tolerance", 0.05, low=0, high=0.5,
                                    low_open=True),
        max_strokes=lt.integer("max_strokes", 30, low=1),
        trajectory=(trajectory[0], trajectory[1]),
        imitation=lt.string("imitation", "replay", choices=("replay", "closed_loop")),
        band_mm=lt.number("band_mm", 2.0, low=0, low_open=True),
        band_hysteresis_mm=lt.number("band_hysteresis_mm", 0.5, low=0, high=50),
        pulse_below_mm=lt.number("pulse_below_mm", 15.0, low=0),
        min_pulse_s=lt.number("min_pulse_ms", 20, low=0, high=1000) / 1000,
        max_pulse_s=lt.number("max_pulse_ms", 100, low=0, high=5000) / 1000,
        stop_time_s=lt.number("stop_time_ms", 60, low=0) / 1000,
        settle_s=lt.number("settle_ms", 150, low=0) / 1000,
        move_timeout_s=lt.number("move_timeout_ms", 4000, low=1) / 1000,
        home_tolerance_mm=lt.number("home_tolerance_mm", 3, low=0, low_open=True),
        z_time_s=lt.number("z_time_ms", 300, low=0) / 1000,
    )
    lt.finish()

    z = r.table("telemetry")
    telemetry = TelemetryConfig(
        enabled=z.boolean("enabled", True),
        mode=z.string("mode", "peer", choices=("peer", "client", "router")),
        listen=z.strings("listen", ["tcp/127.0.0.1:0"]),
        connect=z.strings("connect", []),
        rate_hz=z.number("rate_hz", 50, low=0, high=10000, low_open=True),
        queue=z.integer("queue", 256, low=1),
    )
    for key, endpoints in (("listen", telemetry.listen), ("connect", telemetry.connect)):
        for e in endpoints:
            if not e.startswith(("tcp/", "udp/", "unixsock-stream/", "quic/", "tls/")):
                raise z.fail(key, f"endpoint {e!r} is not PROTOCOL/ADDRESS:PORT")
    if telemetry.mode == "client" and not telemetry.connect:
        raise z.fail("connect", "mode 'client' needs at least one router endpoint")
    z.finish()
    r.finish()
    return Profile(path=path, station=name, device=device, emulator=emulator,
                   start_emulator=start_emulator, cycle=cycle, axes=lengths, modbus=modbus,
                   can=can, io=io,
                   plant=plant, tutor=tutor, lfd=lfd, telemetry=telemetry, document=doc)
