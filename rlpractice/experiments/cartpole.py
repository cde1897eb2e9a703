"""Chapter 1 headless: `rlpractice run cartpole` (textbook vs fast REINFORCE, then noisy eyes).

Writes `learning_curves.png` (textbook and fast REINFORCE over seeds) and `noise_study.png` (the
fast variant at several observation-noise levels) and returns the numbers behind them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rlpractice.budget import budget
from rlpractice.plotting import plot_learning_curves, save_figure
from rlpractice.repro import spawn_seeds

TEXTBOOK = {"num_envs": 1, "baseline": None, "lr": 0.01}  # one episode per update
EVAL_EPISODES = 20


def train_runs(seeds: list[int], max_env_steps: int, **kwargs) -> list:
    """One `reinforce` run per seed with the same settings; returns the `TrainResult`s."""
    from rlpractice.cartpole import reinforce

    return [
        reinforce(seed=s, max_env_steps=max_env_steps, show_progress=False, **kwargs) for s in seeds
    ]


def curves(results: list) -> list[tuple[np.ndarray, np.ndarray]]:
    """(env step at each episode's end, episode return) per run, for `plot_learning_curves`."""
    return [(np.array(r.episode_end_steps), np.array(r.episode_returns)) for r in results]


def summary(results: list, *, obs_noise_std: float, seed: int) -> dict:
    """Greedy evaluation returns and costs of a group of runs, as plain numbers for JSON."""
    from rlpractice.cartpole import evaluate

    greedy = [
        float(
            evaluate(
                r.policy, episodes=EVAL_EPISODES, seed=seed + i, obs_noise_std=obs_noise_std
            ).mean()
        )
        for i, r in enumerate(results)
    ]
    return {
        "greedy_return_per_seed": greedy,
        "greedy_return_mean": float(np.mean(greedy)),
        "last_training_returns_mean": float(
            np.mean([np.mean(r.episode_returns[-10:]) for r in results])
        ),
        "env_steps": [r.env_steps for r in results],
        "cpu_seconds": [round(r.cpu_seconds, 3) for r in results],
    }


def run(out_dir: Path, seed: int) -> dict:
    """The chapter's experiments at the current budget; figures go to `out_dir`."""
    import matplotlib.pyplot as plt

    from rlpractice.cartpole import ENV_ID, UniformPolicy, evaluate

    n_seeds = budget(tiny=2, small=3, full=5)
    textbook_steps = budget(tiny=3_000, small=10_000, full=20_000)
    fast_steps = budget(tiny=30_000, small=100_000, full=200_000)
    noise_levels = budget(tiny=[0.0, 0.1], full=[0.0, 0.05, 0.1, 0.2])
    smooth = budget(tiny=5, small=20, full=50)

    seeds = spawn_seeds(seed, n_seeds)
    random_return = float(evaluate(UniformPolicy(), episodes=100, seed=seed, greedy=False).mean())
    textbook = train_runs(seeds, textbook_steps, **TEXTBOOK)
    fast = train_runs(seeds, fast_steps)
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_learning_curves(
        {
            "textbook (1 env, no baseline)": curves(textbook),
            "fast (32 envs, baseline)": curves(fast),
        },
        ax=ax,
        smooth=smooth,
        title="REINFORCE on CartPole-v1",
    )
    save_figure(fig, out_dir / "learning_curves.png")
    plt.close(fig)

    # noise 0 with the same seeds and budget is exactly the fast run above: reuse it
    noise_runs = {
        std: fast if std == 0 else train_runs(seeds, fast_steps, obs_noise_std=std)
        for std in noise_levels
    }
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_learning_curves(
        {f"noise std {std}": curves(runs) for std, runs in noise_runs.items()},
        ax=ax,
        smooth=smooth,
        title="Fast REINFORCE with noisy observations",
    )
    save_figure(fig, out_dir / "noise_study.png")
    plt.close(fig)

    return {
        "env_id": ENV_ID,
        "seeds": seeds,
        "random_return": random_return,
        "textbook": {
            "max_env_steps": textbook_steps,
            **summary(textbook, obs_noise_std=0.0, seed=seed),
        },
        "fast": {"max_env_steps": fast_steps, **summary(fast, obs_noise_std=0.0, seed=seed)},
        "noise_study": {
            str(std): summary(runs, obs_noise_std=std, seed=seed)
            for std, runs in noise_runs.items()
        },
    }
