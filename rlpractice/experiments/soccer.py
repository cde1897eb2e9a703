"""Chapter 3 headless: Littman's Table 3 (MR, MM, QR, QQ), learning curves, sensitivity.

`rlpractice run soccer --budget full` trains each of the paper's four settings for 10^6 steps
on five seeds and writes the table beside the published numbers into metrics.json.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from rlpractice import marl, soccer
from rlpractice.budget import budget
from rlpractice.nb import progress
from rlpractice.plotting import plot_learning_curves, save_figure
from rlpractice.repro import spawn_seeds


def _summary(values: np.ndarray) -> dict:
    return {
        "mean": float(np.mean(values)),
        "std": float(np.std(values)),
        "per_seed": [float(v) for v in values],
    }


def run(out_dir: Path, seed: int) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = budget(tiny=20_000, small=200_000, full=1_000_000)  # training steps per player
    n_seeds = budget(tiny=1, small=3, full=5)  # independent runs of every setting
    test_steps = budget(tiny=10_000, small=100_000, full=100_000)  # Littman's test length
    checkpoints = budget(tiny=3, small=8, full=10)  # evaluations along the learning curves
    seeds = spawn_seeds(seed, n_seeds)
    metrics: dict = {"steps": steps, "seeds": seeds, "test_steps": test_steps}

    # the exact minimax solution: its worst case is 50%, the bar a learner aims at
    shapley = marl.shapley_minimax()
    metrics["shapley_worst_case"] = marl.worst_case(shapley.policy_a, "A")
    metrics["shapley_value_at_start"] = float(shapley.V[list(soccer.START_STATES)].mean())

    # throughput of the compiled loop, MR setting
    player_a, player_b = marl.make_players("MR", steps=steps)
    start = time.perf_counter()
    marl.train(player_a, player_b, steps=steps, seed=seed)
    metrics["mr_train_seconds"] = time.perf_counter() - start

    table, curves = marl.table3(
        steps=steps,
        seeds=seeds,
        test_steps=test_steps,
        challenger_steps=steps,
        checkpoints=checkpoints,
        progress=lambda jobs: progress(jobs, desc="Table 3"),
    )
    metrics["table3"] = {s: {k: _summary(v) for k, v in m.items()} for s, m in table.items()}
    metrics["published_table3"] = marl.PUBLISHED_TABLE3
    fig, ax = plt.subplots(figsize=(7, 3.5))
    width = 0.2
    x = np.arange(len(marl.SETTINGS))
    for i, key in enumerate(("vs_random", "vs_challenger", "worst_case")):
        means = [table[s][key].mean() for s in marl.SETTINGS]
        errors = [table[s][key].std() for s in marl.SETTINGS]
        ax.bar(x + (i - 1.5) * width, means, width, yerr=errors, label=key.replace("_", " "))
    published = [marl.PUBLISHED_TABLE3[s]["vs_challenger"] for s in marl.SETTINGS]
    ax.bar(x + 1.5 * width, published, width, label="paper: vs challenger", color="gray")
    ax.set_xticks(x, marl.SETTINGS)
    ax.set_ylabel("% of decided games won")
    ax.legend(fontsize=7)
    ax.set_title(f"Table 3 at {steps} steps, {n_seeds} seed(s)")
    save_figure(fig, out_dir / "table3.png")
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key in zip(axes, ("vs_random", "worst_case"), strict=True):
        runs = {s: [(c["steps"], c[key]) for c in curves[s]] for s in marl.SETTINGS}
        plot_learning_curves(
            runs, ax=ax, xlabel="training steps", ylabel=f"% won ({key.replace('_', ' ')}, exact)"
        )
    save_figure(fig, out_dir / "learning_curves.png")
    plt.close(fig)

    metrics["sensitivity_MR"] = marl.sensitivity(steps=steps, seed=seeds[0])

    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.4))
    soccer.draw_board(soccer.START_STATES[0], ax=axes[0], title="start (A has the ball)")
    # the probabilistic choice: A with the ball, B in front of the goal
    mixed = soccer.encode(soccer.cell(1, 1), soccer.cell(1, 0), soccer.BALL_A)
    soccer.draw_board(
        mixed, ax=axes[1], policy=shapley.policy_a[mixed], title="minimax strategy of A (Shapley)"
    )
    save_figure(fig, out_dir / "boards.png")
    plt.close(fig)
    return metrics
