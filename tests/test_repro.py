import random

import numpy as np
import pytest
import torch

from rlpractice.repro import make_rng, seed_everything, spawn_seeds


def test_make_rng_is_repeatable_and_passes_generators_through():
    assert make_rng(3).integers(1 << 30) == make_rng(3).integers(1 << 30)
    assert make_rng(3).integers(1 << 30) != make_rng(4).integers(1 << 30)
    rng = np.random.default_rng(0)
    assert make_rng(rng) is rng


def test_spawn_seeds_are_distinct_and_repeatable():
    seeds = spawn_seeds(7, 5)
    assert seeds == spawn_seeds(7, 5)
    assert len(set(seeds)) == 5


def test_seed_everything_repeats_python_numpy_torch():
    def draw():
        legacy = np.random.rand()  # noqa: NPY002
        return random.random(), legacy, torch.rand(1).item()

    seed_everything(11)
    first = draw()
    seed_everything(11)
    assert draw() == first


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True])
def test_bad_seeds_are_rejected(bad):
    with pytest.raises(ValueError, match="seed"):
        make_rng(bad)
