"""Chapter 2's experiments, headless: `rlpractice run irl`. The notebook calls the same functions.

1. the book's two fixed demonstration sets with LP IRL and MaxEnt IRL;
2. Ng & Russell's 5 x 5 grid (30% noise, absorbing upper-right goal) with and without the L1
   penalty, at gamma 0.2 and 0.9;
3. EVD against the number of noisy-expert demonstrations, over seeds;
4. run time against grid size.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from rlpractice import irl
from rlpractice.budget import budget
from rlpractice.gridworld import GridWorld, book_demos, noisy_expert_demos
from rlpractice.nb import progress
from rlpractice.repro import spawn_seeds

METHODS = ("LP IRL (section 3)", "LP IRL sampled (section 5)", "MaxEnt IRL")


def disagreeing_states(P: np.ndarray, demos: list[np.ndarray]) -> list[int]:
    """States where the demonstrations leave by different actions (so no one policy fits)."""
    actions: dict[int, set[int]] = {}
    for demo in demos:
        for s, s_next in zip(demo[:-1], demo[1:], strict=True):
            actions.setdefault(int(s), set()).add(int(np.argmax(P[:, s, s_next])))
    return sorted(s for s, acts in actions.items() if len(acts) > 1)


def fixed_set(which: int, *, gamma: float = 0.9, l1: float = 0.5) -> dict:
    """LP IRL (policy read off the demonstrations) and MaxEnt IRL on one of the book's sets."""
    world = GridWorld(5)
    demos = book_demos(which)
    policy = irl.policy_from_demos(world.P, demos)
    lp_reward = irl.lp_irl(world.P, policy, gamma=gamma, l1=l1)
    maxent = irl.maxent_irl(world.P, demos)
    return {
        "world": world,
        "demos": demos,
        "policy": policy,
        "lp_reward": lp_reward,
        "lp_certified": irl.certifies_optimal(world.P, policy, lp_reward, gamma),
        "maxent": maxent,
        "disagreements": disagreeing_states(world.P, demos),
    }


def ng_russell(gamma: float, l1: float) -> dict:
    """Ng & Russell's 5 x 5 experiment: the expert is optimal for reward 1 at the absorbing
    upper-right goal under 30% noise; LP IRL recovers a reward from that policy."""
    world = GridWorld(5, slip=0.3, start=20, goal=4)
    _, expert = irl.value_iteration(world.P, world.goal_reward(), gamma)
    reward = irl.lp_irl(world.P, expert, gamma=gamma, l1=l1, r_max=1.0)
    l1_mass = np.abs(reward).sum()
    return {
        "world": world,
        "expert": expert,
        "reward": reward,
        "certified": irl.certifies_optimal(world.P, expert, reward, gamma),
        "goal_share": float(abs(reward[world.goal]) / l1_mass) if l1_mass > 0 else 0.0,
    }


def learn_all(world: GridWorld, demos: list[np.ndarray], *, gamma: float, seed: int) -> dict:
    """Each method's reward (n_states,) from the same demonstrations."""
    policy = irl.policy_from_demos(world.P, demos)
    return {
        METHODS[0]: irl.lp_irl(world.P, policy, gamma=gamma, l1=0.5),
        METHODS[1]: irl.lp_irl_sampled(
            world.P, demos, gamma=gamma, n_rounds=10, n_rollouts=50, rng=seed
        ).reward,
        METHODS[2]: irl.maxent_irl(world.P, demos, l2=1.0).reward,
    }


def evd_vs_demos(
    n_demos: list[int],
    seeds: list[int],
    *,
    size: int = 5,
    slip: float = 0.1,
    noise_prob: float = 0.2,
    gamma: float = 0.9,
    show_progress: bool = False,
) -> dict[str, np.ndarray]:
    """Normalised EVD of each method's reward, shape (len(n_demos), len(seeds)), for the book's
    noisy expert on a `size` grid (start top-left, goal bottom-right)."""
    world = GridWorld(size, slip=slip)
    true_reward = world.goal_reward()
    out = {m: np.empty((len(n_demos), len(seeds))) for m in METHODS}
    jobs = [(i, j) for i in range(len(n_demos)) for j in range(len(seeds))]
    for i, j in progress(jobs, desc="EVD sweep", disable=not show_progress):
        demos = noisy_expert_demos(
            world, n_demos[i], noise_prob=noise_prob, max_steps=4 * size, rng=seeds[j]
        )
        for method, reward in learn_all(world, demos, gamma=gamma, seed=seeds[j]).items():
            evd = irl.expected_value_difference(
                world.P, true_reward, reward, gamma=gamma, start_dist=world.start
            )
            out[method][i, j] = evd.normalized
    return out


def runtime_vs_size(sizes: list[int], *, n_demos: int = 1000, seed: int = 0) -> dict:
    """Seconds for LP IRL (known policy) and MaxEnt IRL (soft-expert demonstrations, H = 3N,
    uniform start) on N x N grids with slip 0.3, as in benchmarks/bench_irl.py."""
    times = {"LP IRL": [], "MaxEnt IRL": [], "MaxEnt iterations": []}
    irl.maxent_irl(GridWorld(3).P, [np.array([0, 1, 2])])  # compile before timing
    for N in sizes:
        world = GridWorld(N, slip=0.3)
        start = np.full(world.n_states, 1.0 / world.n_states)
        demos = irl.soft_expert_demos(world.P, world.goal_reward(), n_demos, 3 * N, start, seed)
        t0 = time.perf_counter()
        result = irl.maxent_irl(world.P, demos, start_dist=start, max_iters=5000)
        times["MaxEnt IRL"].append(time.perf_counter() - t0)
        times["MaxEnt iterations"].append(result.iterations)
        _, expert = irl.value_iteration(world.P, world.goal_reward(), 0.99)
        t0 = time.perf_counter()
        irl.lp_irl(world.P, expert, gamma=0.99, l1=1.05)
        times["LP IRL"].append(time.perf_counter() - t0)
    return times


# ----- figures --------------------------------------------------------------------------------


def reward_panel(ax, world: GridWorld, reward: np.ndarray, title: str, *, gamma: float = 0.9):
    """A reward heatmap with the arrows of the policy that is optimal for that reward."""
    from rlpractice.plotting import plot_grid_values, plot_policy_arrows

    plot_grid_values(reward, ax=ax, start=world.start, goal=world.goal, title=title)
    plot_policy_arrows(irl.greedy_policy(world.P, reward, gamma), ax=ax, color="red")
    return ax


def figure_fixed_sets(results: dict[int, dict]):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 2, figsize=(10, 4.2 * len(results)), squeeze=False)
    for row, (which, res) in enumerate(results.items()):
        reward_panel(axes[row, 0], res["world"], res["lp_reward"], f"set {which}: LP IRL")
        maxent = res["maxent"].reward
        reward_panel(axes[row, 1], res["world"], maxent, f"set {which}: MaxEnt IRL")
    fig.tight_layout()
    return fig


def figure_ng_russell(runs: dict[tuple[float, float], dict]):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(runs), figsize=(4.6 * len(runs), 4), squeeze=False)
    for ax, ((gamma, l1), res) in zip(axes[0], runs.items(), strict=True):
        title = f"gamma={gamma}, lambda={l1}\ngoal share {res['goal_share']:.2f}"
        reward_panel(ax, res["world"], res["reward"], title, gamma=gamma)
    fig.tight_layout()
    return fig


def figure_evd(n_demos: list[int], evd: dict[str, np.ndarray]):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for method, values in evd.items():
        mean = values.mean(axis=1)
        (line,) = ax.plot(n_demos, mean, marker="o", label=f"{method} ({values.shape[1]} seeds)")
        ax.fill_between(
            n_demos, values.min(axis=1), values.max(axis=1), alpha=0.2, color=line.get_color()
        )
    ax.axhline(1.0, color="grey", ls="--", label="zero reward (uniform policy)")
    ax.set_xscale("log")
    ax.set_xlabel("number of demonstrations")
    ax.set_ylabel("normalised EVD (lower is better)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def figure_runtime(sizes: list[int], times: dict):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for method in ("LP IRL", "MaxEnt IRL"):
        ax.plot(np.square(sizes), times[method], marker="o", label=method)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("number of states N^2")
    ax.set_ylabel("seconds")
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def run(out_dir: Path, seed: int) -> dict:
    """All four experiments at the current budget; writes four PNGs, returns the metrics."""
    import matplotlib.pyplot as plt

    from rlpractice.plotting import save_figure

    n_demos = budget(tiny=[3, 10], small=[1, 5, 20, 100], full=[1, 2, 5, 10, 20, 50, 100])
    n_seeds = budget(tiny=1, small=3, full=5)
    sizes = budget(tiny=[4, 6], small=[5, 10, 20], full=[5, 10, 20, 32])

    fixed = {which: fixed_set(which) for which in (1, 2)}
    save_figure(figure_fixed_sets(fixed), out_dir / "fixed_sets.png")
    settings = [(0.2, 0.0), (0.2, 1.05), (0.9, 0.0), (0.9, 3.0)]
    ng = {key: ng_russell(*key) for key in settings}
    save_figure(figure_ng_russell(ng), out_dir / "ng_russell.png")
    evd = evd_vs_demos(n_demos, spawn_seeds(seed, n_seeds))
    save_figure(figure_evd(n_demos, evd), out_dir / "evd_vs_demos.png")
    times = runtime_vs_size(sizes, seed=seed)
    save_figure(figure_runtime(sizes, times), out_dir / "runtime.png")
    plt.close("all")
    return {
        "fixed_sets": {
            str(w): {
                "lp_certified": r["lp_certified"],
                "maxent_converged": r["maxent"].converged,
                "maxent_iterations": r["maxent"].iterations,
                "disagreeing_states": r["disagreements"],
            }
            for w, r in fixed.items()
        },
        "ng_russell": {
            f"gamma={g},lambda={l1}": {"goal_share": r["goal_share"], "certified": r["certified"]}
            for (g, l1), r in ng.items()
        },
        "evd_vs_demos": {
            "n_demos": n_demos,
            **{m: v.mean(axis=1).tolist() for m, v in evd.items()},
        },
        "runtime": {"sizes": sizes, **times},
    }
