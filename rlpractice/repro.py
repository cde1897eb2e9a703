"""Reproducibility: seed the global generators once, pass explicit generators everywhere else."""

from __future__ import annotations

import random
import sys

import numpy as np


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def make_rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    """A `numpy.random.Generator` from a seed; a Generator passes through unchanged."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(_check_seed(seed))


def spawn_seeds(seed: int, n: int) -> list[int]:
    """`n` independent integer seeds derived from one (for seeds of several runs or workers)."""
    if n < 0:
        raise ValueError(f"n must be non-negative, got {n}")
    children = np.random.SeedSequence(_check_seed(seed)).spawn(n)
    return [int(child.generate_state(1)[0]) for child in children]


def seed_everything(seed: int, *, deterministic_torch: bool = False) -> None:
    """Seed Python's `random`, NumPy's legacy global generator and, if imported, torch.

    Library code in this package takes explicit seeds or generators; this is for the code that
    other libraries run (weight initialisation, dropout, samplers).
    """
    seed = _check_seed(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 (other libraries still draw from it)
    torch = sys.modules.get("torch")
    if torch is None:
        try:
            import torch
        except ImportError:
            return
    torch.manual_seed(seed)
    if deterministic_torch:
        torch.use_deterministic_algorithms(True)
