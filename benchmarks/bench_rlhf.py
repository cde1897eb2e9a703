"""GRPO vs RLOO on the offline tiny profile at the `small` budget, side by side in one process.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_rlhf.py            # 100 steps, seeds 0 1 2

For each algorithm and seed: fine-tune the tiny GPT-2 for `--steps` optimizer steps (32 responses
per step = 4 prompts x 8 samples, 20 new tokens, beta 0.2, lr 1e-4), then judge 256 held-out
prompts. Prints medians over seeds of the CPU seconds of `trainer.train()` (process time, one
torch thread), the VADER positive share before/after, KL to the reference (nats per response),
the mean response length, and the ratios GRPO / RLOO. The issue's target: share from about 0.5 to
>= 0.9, length not below half the base model's, within 60 s of CPU training.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TQDM_DISABLE", "1")

import numpy as np  # noqa: E402

from rlpractice.rlhf import evaluate, finetune, load_profile  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-eval", type=int, default=256)
    args = parser.parse_args()

    profile = load_profile("tiny")
    base = evaluate(profile, profile.policy, n=args.n_eval, seed=1000)
    rows = {}
    for algorithm in ("grpo", "rloo"):
        runs = []
        for seed in args.seeds:
            result = finetune(
                profile, algorithm=algorithm, steps=args.steps, seed=seed, show_progress=False
            )
            after = evaluate(profile, result.model, n=args.n_eval, seed=1000)
            runs.append({"cpu": result.cpu_seconds, "wall": result.wall_seconds, **after})
            print(
                f"  {algorithm} seed {seed}: cpu {result.cpu_seconds:.1f} s, "
                f"judge {after['judge_positive']:.3f}, kl {after['kl']:.2f}, "
                f"length {after['length_mean']:.1f}",
                flush=True,
            )
        rows[algorithm] = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
        rows[algorithm]["judge_min"] = float(min(r["judge_positive"] for r in runs))

    print(f"\ntiny profile, {args.steps} steps, seeds {args.seeds}, medians; base model:")
    print(
        f"  judge positive {base['judge_positive']:.3f}, reward {base['reward_mean']:.2f}, "
        f"length {base['length_mean']:.1f} tokens\n"
    )
    header = (
        f"{'algorithm':9s} {'CPU s':>7s} {'wall s':>7s} {'judge before':>12s} {'judge after':>11s}"
        f" {'(min)':>6s} {'reward':>7s} {'KL':>6s} {'length':>7s}"
    )
    print(header)
    print("-" * len(header))
    for algorithm, r in rows.items():
        print(
            f"{algorithm.upper():9s} {r['cpu']:7.1f} {r['wall']:7.1f}"
            f" {base['judge_positive']:12.3f} {r['judge_positive']:11.3f} {r['judge_min']:6.3f}"
            f" {r['reward_mean']:7.2f}"
            f" {r['kl']:6.2f} {r['length_mean']:7.1f}"
        )
    g, r = rows["grpo"], rows["rloo"]
    print(
        f"\nratio GRPO / RLOO: CPU seconds {g['cpu'] / r['cpu']:.2f}, "
        f"judge share {g['judge_positive'] / r['judge_positive']:.2f}, KL {g['kl'] / r['kl']:.2f}, "
        f"length {g['length_mean'] / r['length_mean']:.2f}"
    )
    ok = all(
        x["judge_positive"] >= 0.9
        and x["length_mean"] >= 0.5 * base["length_mean"]
        and x["cpu"] <= 60
        for x in rows.values()
    )
    print(f"target (share >= 0.9, length >= half the base, <= 60 CPU s) met by both: {ok}")


if __name__ == "__main__":
    main()
