"""Argument checks shared by the RLHF modules: a ValueError that names the bad argument."""

from __future__ import annotations

import math
from numbers import Real
from typing import Any


def check_int(name: str, value: Any, minimum: int = 1) -> int:
    """`value` if it is an int >= `minimum` (bools rejected), else a ValueError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return value


def check_positive(name: str, value: Any) -> float:
    """`value` if it is a positive finite real number, else a ValueError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, Real) or not 0 < value < math.inf:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def check_nonnegative(name: str, value: Any) -> float:
    """`value` if it is a finite real number >= 0, else a ValueError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, Real) or not 0 <= value < math.inf:
        raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    return float(value)
