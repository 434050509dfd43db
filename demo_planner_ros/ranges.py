"""Allowed ranges of numbers (planner settings, segmentation settings, command-line flags): one test
and one wording for "a finite number >= lo (or > lo) and <= hi". Imports nothing heavy: the CLI's
argument module uses it while building the parser."""

from __future__ import annotations

import math


def in_range(value: float, lo: float, hi: float, open_lo: bool) -> bool:
    return math.isfinite(value) and lo <= value <= hi and not (open_lo and value == lo)


def range_text(lo: float, hi: float, open_lo: bool) -> str:
    low = f"> {lo:g}" if open_lo else f">= {lo:g}"
    return low if math.isinf(hi) else f"{low} and <= {hi:g}"
