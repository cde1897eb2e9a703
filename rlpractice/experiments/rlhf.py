"""Chapter 4 headless: reward model from preferences, RLOO and GRPO fine-tuning, honest judging.

`rlpractice run rlhf --budget tiny --out DIR` writes `reward_model.png`, `training_curves.png`,
`before_after.csv` and `metrics.json` (before/after reward, judge share, KL and length per
algorithm). The profile is `auto` (the hub models when reachable, else the offline tiny one);
`RLPRACTICE_RLHF_PROFILE=tiny` forces the offline one.
"""

from __future__ import annotations

from pathlib import Path

from rlpractice.budget import budget


def run(out_dir: Path, seed: int) -> dict:
    import matplotlib.pyplot as plt

    from rlpractice.plotting import save_figure
    from rlpractice.rlhf import compare, evaluate, finetune, load_profile, train_reward_model
    from rlpractice.rlhf.plots import plot_training

    steps = budget(tiny=12, small=100, full=200)  # RL optimizer steps per algorithm
    rm_steps = budget(tiny=20, small=100, full=300)  # reward-model optimizer steps
    n_eval = budget(tiny=64, small=256, full=512)  # held-out prompts per evaluation

    profile = load_profile()
    metrics: dict = {"profile": profile.name, "steps": steps}

    rm = train_reward_model(profile, steps=rm_steps, seed=seed, show_progress=False)
    metrics["reward_model_accuracy"] = rm.accuracy
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([h["step"] for h in rm.history], [h["loss"] for h in rm.history])
    ax.set(xlabel="optimizer step", ylabel="Bradley-Terry loss", title="reward model")
    save_figure(fig, out_dir / "reward_model.png")
    plt.close(fig)

    metrics["base"] = evaluate(profile, profile.policy, n=n_eval, seed=seed)
    results = {}
    for algorithm in ("rloo", "grpo"):
        result = finetune(profile, algorithm=algorithm, steps=steps, seed=seed, show_progress=False)
        results[algorithm.upper()] = [result]
        metrics[algorithm] = {
            **evaluate(profile, result.model, n=n_eval, seed=seed),
            "cpu_seconds": result.cpu_seconds,
        }
    fig = plot_training(results, smooth=max(1, steps // 10))
    save_figure(fig, out_dir / "training_curves.png")
    plt.close(fig)
    table = compare(profile, profile.policy, results["GRPO"][0].model, n=8, seed=seed)
    table.to_csv(out_dir / "before_after.csv", index=False)
    return metrics
