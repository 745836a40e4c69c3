"""The S7 driver's profile tables: where the PLC is and how long to wait for it (``[s7]``), and
its tags (``[tags]``): every address the bridge reads or writes, as TIA Portal names them."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Annotated

from hil_devices.s7comm.plan import write_plan
from pydantic import AfterValidator, Field

from hil.config.kit import Range, Table, Text
from hil.config.profile import Profile
from hil.station import s7_tags as tags_mod
from hil.station.backoff import ReconnectConfig
from hil.station.contract import BRIDGE_WORDS, INPUT_BITS, OUTPUT_BITS, POSITION_WORDS
from hil.station.s7_tags import DATA_BLOCK, INPUTS, OUTPUTS, Tag

Port = Annotated[int, Range(0, 65535)]
WRITTEN = (*BRIDGE_WORDS, *OUTPUT_BITS)
"""The data-block tags the bridge writes each cycle: its words, and the command bit of every
output (the PLC copies each to its %Q under the heartbeat watchdog; the bridge never writes
%Q)."""


class S7Config(ReconnectConfig):
    """Where the PLC is, the PDU to ask for, and how long to wait for it."""

    host: Text = "127.0.0.1"
    port: Port = 102
    rack: Annotated[int, Range(0, 7)] = 0
    slot: Annotated[int, Range(0, 31)] = 1
    """Of the CPU: an S7-1500's is 1 (rack 0, slot 1)."""
    pdu_bytes: Annotated[int, Range(240, 960)] = 480
    """The PDU asked for at connection; the PLC grants this or less (an S7-1500: 480 or 960,
    an S7-1200: 240), and the cycle's read must fit one request of what it grants."""
    timeout_ms: Annotated[float, Range(0.1, 10000)] | None = None
    """How long a cycle's read waits (for the last write's acknowledgment, then its reply);
    default: the whole I/O budget, the one wait of a cycle (the write is not waited for). A
    reply that comes later is taken by the next request."""
    io_budget_ms: Annotated[float, Range(0.1, 1e6)] | None = None
    """What one cycle's read and write may take (default: 80 % of the cycle)."""
    connect_timeout_ms: Annotated[float, Range(0.1, 10000)] | None = None
    """A connection's set-up (TCP, ISO, the S7 negotiation and the check of every tag),
    each step at most this long (default: the I/O budget)."""

    def io_budget_s(self, period_s: float) -> float:
        return float(self.io_budget_ms) / 1000 if self.io_budget_ms else 0.8 * period_s

    def timeout_s(self, period_s: float) -> float:
        if self.timeout_ms is not None:
            return float(self.timeout_ms) / 1000
        return self.io_budget_s(period_s)

    def connect_timeout_s(self, period_s: float) -> float:
        if self.connect_timeout_ms is not None:
            return float(self.connect_timeout_ms) / 1000
        return self.io_budget_s(period_s)

    def problems(self, profile: Profile) -> Iterator[tuple[str, str]]:
        period_ms = profile.cycle.period_ms
        budget_ms = self.io_budget_s(profile.cycle.period_s) * 1000
        if self.io_budget_ms is not None and self.io_budget_ms > period_ms:
            yield "io_budget_ms", f"{self.io_budget_ms:g} is outside (0, {period_ms:g}]"
        if self.timeout_ms is not None and self.timeout_ms > budget_ms:
            yield "timeout_ms", (f"{self.timeout_ms:g} ms (a failed read) does not fit in the "
                                 f"I/O budget of {budget_ms:g} ms (s7.io_budget_ms; the cycle "
                                 f"is {period_ms:g} ms)")
        yield from super().problems(profile)


def _address(text: str) -> str:
    tags_mod.parse(text)
    return text


Address = Annotated[str, AfterValidator(_address)]
TABLES = {"inputs": (INPUTS, "%I"), "outputs": (OUTPUTS, "%Q"), "data": (DATA_BLOCK, "a data "
                                                                         "block (%DB)")}


class TagMap(Table):
    """Tag name -> address and type (``tags.parse``): what the bridge reads of %I (the
    inputs and the analog words), the outputs the PLC drives (%Q: the bridge commands them in
    the data block, never here), and the data block's words and command bits."""

    inputs: dict[str, Address]
    outputs: dict[str, Address] = Field(default_factory=dict)
    data: dict[str, Address]

    def parsed(self, table: str) -> dict[str, Tag]:
        mapped: dict[str, str] = getattr(self, table)
        return {name: tags_mod.parse(text) for name, text in mapped.items()}

    def problems(self, profile: Profile) -> Iterator[tuple[str, str]]:
        for table, (area, what) in TABLES.items():
            parsed = self.parsed(table)
            for name, tag in parsed.items():
                if tag.area != area:
                    yield f"{table}.{name}", f"{tag} is not in {what}"
            yield from _overlaps(table, parsed)
        inputs, data = self.parsed("inputs"), self.parsed("data")
        for name in sorted(set(inputs) & set(data)):
            if "BOOL" not in (inputs[name].type, data[name].type):
                yield f"data.{name}", ("a word of this name is in tags.inputs too: the image "
                                       "has one word of each name")
        yield from _required("inputs", inputs, INPUT_BITS, ("BOOL",), "an input bit")
        yield from _required("inputs", inputs, POSITION_WORDS, ("INT", "WORD"),
                             "an analog input word")
        yield from _required("data", data, BRIDGE_WORDS, ("INT", "WORD"), "a data-block word")
        yield from _required("data", data, OUTPUT_BITS, ("BOOL",),
                             "the output's command bit in the data block")
        blocks = sorted({t.db for t in data.values()})
        if len(blocks) > 1:
            yield "data", (f"the tags are in DB{', DB'.join(map(str, blocks))}: the bridge "
                           f"reads and writes one data block")
        if all(n in data and data[n].area == DATA_BLOCK for n in WRITTEN):
            try:
                write_plan(data, WRITTEN)
            except ValueError as exc:
                yield "data", str(exc)


def _required(table: str, parsed: Mapping[str, Tag], names: tuple[str, ...],
              types: tuple[str, ...], what: str) -> Iterator[tuple[str, str]]:
    for name in names:
        if name not in parsed:
            yield f"{table}.{name}", f"missing (the program needs this signal: {what})"
        elif parsed[name].type not in types:
            yield f"{table}.{name}", (f"{parsed[name]} is {parsed[name].type}: {what} is "
                                      f"{' or '.join(types)}")


def _overlaps(table: str, parsed: Mapping[str, Tag]) -> Iterator[tuple[str, str]]:
    seen: dict[tuple[int, int, int], str] = {}
    for name, tag in parsed.items():
        cells = [(tag.db, tag.byte, tag.bit)] if tag.type == "BOOL" else \
            [(tag.db, b, bit) for b in range(tag.byte, tag.end) for bit in range(8)]
        for cell in cells:
            if cell in seen:
                yield f"{table}.{name}", f"{tag} overlaps {seen[cell]}"
                break
            seen[cell] = name
