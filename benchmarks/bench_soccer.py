"""Minimax-Q training throughput in Littman's soccer (MR setting), three ways, one process.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_soccer.py [--linprog-steps 3000]

1. a Python loop that solves each update's matrix game with scipy.optimize.linprog (the peer),
2. the same Python loop with the compiled, certified solver `rlpractice.games` uses,
3. the compiled loop `rlpractice.marl.train`.
The two Python loops are timed over a few thousand steps and extrapolated to 10^6 steps (the
linprog loop would take most of an hour); the compiled loop runs the full 10^6 steps. Medians of
`--repeats` runs. Also the per-game cost of the two solvers on 5 x 5 games.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from rlpractice import games, marl, soccer  # noqa: E402

PAPER_STEPS = 1_000_000


def python_loop(steps: int, solve, seed: int) -> None:
    """Minimax-Q (Figure 1) against a random opponent, step by step in Python."""
    rng = np.random.default_rng(seed)
    next_state, reward_a = soccer.transition_table()
    Q, V = np.ones((800, 5, 5)), np.ones(800)
    pi = np.full((800, 5), 0.2)
    alpha, gamma, explore, decay = 1.0, 0.9, 0.2, marl.LITTMAN_DECAY
    s = soccer.START_STATES[rng.integers(2)]
    for _ in range(steps):
        a = rng.integers(5) if rng.random() < explore else rng.choice(5, p=pi[s])
        o = rng.integers(5)
        order = rng.integers(2)
        s_next, r = next_state[s, a, o, order], reward_a[s, a, o, order]
        target = r if s_next < 0 else r + gamma * V[s_next]
        Q[s, a, o] = (1 - alpha) * Q[s, a, o] + alpha * target
        pi[s], V[s] = solve(Q[s])
        alpha *= decay
        if s_next < 0 or rng.random() < 0.1:
            s = soccer.START_STATES[rng.integers(2)]
        else:
            s = s_next


def fast_solve(M):
    pi, _, value, _, _ = games._solve(M)
    return pi, value


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--linprog-steps", type=int, default=3000)
    parser.add_argument("--fast-steps", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    # warm-up: compile (or load from numba's cache) before timing
    warm_a, warm_b = marl.make_players("MR", steps=1000)
    marl.train(warm_a, warm_b, steps=1000, seed=0)
    python_loop(100, fast_solve, 0)
    python_loop(20, games.solve_zero_sum_linprog, 0)

    def compiled():
        player_a, player_b = marl.make_players("MR", steps=PAPER_STEPS)
        marl.train(player_a, player_b, steps=PAPER_STEPS, seed=0)

    rows = [
        (
            "linprog per update, Python loop",
            args.linprog_steps,
            timed(
                lambda: python_loop(args.linprog_steps, games.solve_zero_sum_linprog, 1),
                args.repeats,
            ),
        ),
        (
            "fast solver, Python loop",
            args.fast_steps,
            timed(lambda: python_loop(args.fast_steps, fast_solve, 1), args.repeats),
        ),
        ("compiled loop (marl.train)", PAPER_STEPS, timed(compiled, args.repeats)),
    ]
    base = rows[0][2] / rows[0][1]
    print(f"Minimax-Q, MR setting, median of {args.repeats} runs\n")
    print("| method | steps timed | steps/s | time for 10^6 steps (s) | speed-up vs linprog |")
    print("|---|---:|---:|---:|---:|")
    for name, steps, seconds in rows:
        per_step = seconds / steps
        note = "" if steps == PAPER_STEPS else " (extrapolated)"
        print(
            f"| {name} | {steps} | {1 / per_step:,.0f} | {per_step * PAPER_STEPS:,.1f}{note} "
            f"| {base / per_step:,.0f}x |"
        )

    rng = np.random.default_rng(0)
    matrices = rng.random((2000, 5, 5))
    lp = timed(lambda: [games.solve_zero_sum_linprog(M) for M in matrices[:300]], args.repeats)
    fast = timed(lambda: [games._solve(M) for M in matrices], args.repeats)
    print("\n| 5 x 5 solver, called from Python | microseconds per game |")
    print("|---|---:|")
    print(f"| scipy linprog (HiGHS) | {lp / 300 * 1e6:,.1f} |")
    print(f"| certified simplex (numba) | {fast / 2000 * 1e6:,.2f} |")
    print(
        f"\nratio: {lp / 300 / (fast / 2000):,.0f}x per game; compiled training loop "
        f"{base / (rows[2][2] / PAPER_STEPS):,.0f}x faster than the linprog loop"
    )


if __name__ == "__main__":
    main()
