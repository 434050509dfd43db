"""Argument checks shared by the subcommands: a number that the planner cannot use is refused at
the command line, with the flag and the allowed range, instead of meaning something else later
(`--max-time nan` used to mean "no limit", `--param translation_noise=-1` a negative sigma)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

# PlannerParams field -> (lowest, highest, lowest excluded); hpp_variant is checked by name.
PLANNER_PARAM_RANGES: dict[str, tuple[float, float, bool]] = {
    "translation_noise": (0.0, math.inf, False),
    "rotation_noise": (0.0, math.pi, False),
    "follow_probability": (0.0, 1.0, False),
    "single_tree_state_weight": (0.0, math.inf, False),
    "eta_sample_tree": (0.0, 1.0, False),
    "extend_step": (0.0, math.inf, True),
    "resolution": (0.0, math.inf, True),
    "validation_resolution": (0.0, math.inf, True),
    "shortcut_attempts": (0, math.inf, False),
    "waypoint_step": (0.0, math.inf, True),
    "reachability_attempts": (1, math.inf, False),
    "sample_period": (0.0, math.inf, True),
}
HPP_VARIANTS = ("hpp", "hpp_shortcut")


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


def check_planner_params(values: dict[str, str]) -> dict[str, str]:
    """The --param overrides unchanged, or ValueError naming the first out of its range."""
    for name, text in values.items():
        if name == "hpp_variant":
            if text not in HPP_VARIANTS:
                raise ValueError(f"--param hpp_variant must be one of {', '.join(HPP_VARIANTS)}, got {text!r}")
            continue
        if name not in PLANNER_PARAM_RANGES:
            continue   # PlannerParams.from_dict names the unknown parameter and the known ones
        lo, hi, open_lo = PLANNER_PARAM_RANGES[name]
        try:
            number(lo, hi, open_lo, integer=isinstance(lo, int))(text)
        except argparse.ArgumentTypeError as exc:
            raise ValueError(f"--param {name} {exc}") from None
    return values
