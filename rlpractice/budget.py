"""Compute budgets: one switch, `RLPRACTICE_BUDGET=tiny|small|full`, sizes every experiment.

`full` (the default) is what the book describes and a student runs; `small` fits a laptop CPU in a
few minutes per chapter; `tiny` is for the tests (seconds per notebook).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TypeVar

T = TypeVar("T")

BUDGETS: tuple[str, ...] = ("tiny", "small", "full")
ENV_VAR = "RLPRACTICE_BUDGET"
DEFAULT = "full"


def _check(name: str) -> str:
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}: choose one of {', '.join(BUDGETS)}")
    return name


def current_budget() -> str:
    """The budget named by `RLPRACTICE_BUDGET` (default `full`), validated."""
    return _check(os.environ.get(ENV_VAR, DEFAULT).strip().lower() or DEFAULT)


def budget(*, tiny: T | None = None, small: T | None = None, full: T | None = None) -> T:
    """The value given for the current budget.

    A level that is not given falls back to the next larger one that is, so
    `budget(tiny=30, full=1000)` is 1000 at `small`.
    The level in use, or a larger one, must be given.
    """
    values = {"tiny": tiny, "small": small, "full": full}
    if all(v is None for v in values.values()):
        raise ValueError("budget() needs a value for at least one of tiny, small, full")
    level = current_budget()
    for name in BUDGETS[BUDGETS.index(level) :]:
        if values[name] is not None:
            return values[name]
    raise ValueError(f"budget() has no value for {level!r} or any larger level: give full=...")


@contextmanager
def using_budget(name: str) -> Iterator[str]:
    """Temporarily set `RLPRACTICE_BUDGET` (for the CLI and for tests)."""
    _check(name)
    previous = os.environ.get(ENV_VAR)
    os.environ[ENV_VAR] = name
    try:
        yield name
    finally:
        if previous is None:
            os.environ.pop(ENV_VAR, None)
        else:
            os.environ[ENV_VAR] = previous
