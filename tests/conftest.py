"""Shared test helpers: the paper's printed tables (copied into tests/data) and Eq. (8) in exact
rational arithmetic, written independently of hil.cell."""

from __future__ import annotations

import csv
from fractions import Fraction
from pathlib import Path

DATA = Path(__file__).parent / "data"


def printed_table(name: str) -> list[list[str]]:
    with (DATA / name).open() as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    return rows[1:]


def eq8(mu1: Fraction, mu_e: Fraction, lf: Fraction) -> Fraction:
    """Eq. (8) exactly as printed: (mu_1 - (1 - mu_E(k)) * lF + 1) / 2."""
    return (mu1 - (1 - mu_e) * lf + 1) / 2


def eq9(mu1: Fraction, mu_e: Fraction, lf: Fraction) -> Fraction:
    """Eq. (9) exactly as printed: (mu_1 + (1 - mu_E(k)) * lF) / 2."""
    return (mu1 + (1 - mu_e) * lf) / 2


def decimals(text: str) -> int:
    return len(text.partition(".")[2])
