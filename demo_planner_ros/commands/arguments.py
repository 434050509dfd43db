"""Argument checks shared by the subcommands: a number that the planner cannot use is refused at
the command line, with the flag and the allowed range, instead of meaning something else later
(`--max-time nan` used to mean "no limit"). Planner parameters (`--param`) are checked by
`planning.api.parse_overrides`."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _range_text(lo: float, hi: float, open_lo: bool) -> str:
    low = f"> {lo:g}" if open_lo else f">= {lo:g}"
    return low if math.isinf(hi) else f"{low} and <= {hi:g}"


def number(lo: float = -math.inf, hi: float = math.inf, open_lo: bool = False,
           integer: bool = False) -> Callable[[str], float]:
    """argparse type: a finite number in the range (NaN and infinities refused)."""
    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if integer else 'a number'}, "
                                             f"got {text!r}") from None
        if not math.isfinite(value) or value < lo or value > hi or (open_lo and value == lo):
            raise argparse.ArgumentTypeError(f"must be a finite number {_range_text(lo, hi, open_lo)}, got {text}")
        return value
    return parse
