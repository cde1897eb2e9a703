"""Time to solve CartPole-v1: fast REINFORCE, textbook REINFORCE and Stable-Baselines3 PPO.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_cartpole.py            # 5 seeds, ~10 min
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_cartpole.py --seeds 2  # quicker look

Solved means the greedy policy's mean return over 20 fresh episodes reaches 475. Every method
is checked the same way: with `rlpractice.cartpole.play_episodes` on 20 side-by-side episodes,
only once its recent training returns reach 0.3 * 475, at most once per 1,000 training steps,
stopping a check early once it can no longer pass. The clock is CPU seconds of this process
(`time.process_time`), checks included, so other load on the machine matters less than for
wall time. PPO uses the rl-baselines3-zoo
hyperparameters for CartPole-v1 (n_envs 8, n_steps 32, batch 256, gae_lambda 0.8, gamma 0.98,
n_epochs 20, ent_coef 0, learning rate and clip range decayed linearly from 1e-3 and 0.2 over
the zoo's 1e5 steps). Needs the `bench` extra: `pip install -e ".[bench]"`.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
import torch

from rlpractice import cartpole
from rlpractice.repro import spawn_seeds

TARGET, EVAL_EPISODES, EVAL_FRACTION, EVAL_INTERVAL = 475.0, 20, cartpole.EVAL_FRACTION, 1_000
PPO_MAX_STEPS = 100_000  # the zoo's n_timesteps; the schedules decay over it
TEXTBOOK_MAX_STEPS = 100_000
FAST_MAX_STEPS = 300_000


def run_reinforce(seed: int, noise: float, **kwargs) -> dict:
    result = cartpole.reinforce(
        seed=seed,
        obs_noise_std=noise,
        target_return=TARGET,
        eval_episodes=EVAL_EPISODES,
        eval_fraction=EVAL_FRACTION,
        eval_interval=EVAL_INTERVAL,
        show_progress=False,
        **kwargs,
    )
    return {"solved": result.solved, "steps": result.env_steps, "cpu": result.cpu_seconds}


def run_ppo(seed: int, noise: float, max_steps: int = PPO_MAX_STEPS) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    # PPO(seed=seed) seeds the vector env itself (SB3's set_random_seed calls env.seed)
    _, noise_seed, eval_seed = spawn_seeds(seed, 3)

    def make(i: int):
        def thunk():
            env = Monitor(gym.make(cartpole.ENV_ID))
            return cartpole.NoisyObservation(env, noise, noise_seed + i) if noise > 0 else env

        return thunk

    venv = DummyVecEnv([make(i) for i in range(8)])
    eval_envs = cartpole._make_envs(cartpole.ENV_ID, EVAL_EPISODES, noise, noise_seed + 100, "auto")
    eval_rng = np.random.default_rng(eval_seed)

    def linear(start: float):
        return lambda progress_remaining: progress_remaining * start

    class SolvedCheck(BaseCallback):
        solved = False
        last_check = -EVAL_INTERVAL

        def _on_step(self) -> bool:  # after each vector step of the 8 training envs
            infos = self.model.ep_info_buffer
            if not any(self.locals["dones"]) or len(infos) < 10:
                return True
            if self.num_timesteps - self.last_check < EVAL_INTERVAL:
                return True
            if np.mean([info["r"] for info in list(infos)[-10:]]) < EVAL_FRACTION * TARGET:
                return True
            self.last_check = self.num_timesteps

            def act(obs):
                return self.model.predict(obs, deterministic=True)[0]

            _, _, rewards, _ = cartpole.play_episodes(
                eval_envs,
                act,
                seed=int(eval_rng.integers(2**31)),
                target_total=TARGET * EVAL_EPISODES,
            )
            self.solved = bool(rewards.sum(axis=0).mean() >= TARGET)
            return not self.solved

    check = SolvedCheck()
    cpu0 = time.process_time()
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=32,
        batch_size=256,
        gae_lambda=0.8,
        gamma=0.98,
        n_epochs=20,
        ent_coef=0.0,
        learning_rate=linear(1e-3),
        clip_range=linear(0.2),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=max_steps, callback=check)
    cpu = time.process_time() - cpu0
    venv.close()
    eval_envs.close()
    return {"solved": check.solved, "steps": int(model.num_timesteps), "cpu": cpu}


METHODS = {
    "fast REINFORCE": lambda seed, noise: run_reinforce(seed, noise, max_env_steps=FAST_MAX_STEPS),
    "textbook REINFORCE": lambda seed, noise: run_reinforce(
        seed, noise, max_env_steps=TEXTBOOK_MAX_STEPS, num_envs=1, baseline=None, lr=0.01
    ),
    "SB3 PPO (zoo)": run_ppo,
}


def summarise(runs: list[dict]) -> tuple[float, float, float, float, int]:
    """(median steps of the solved runs, CPU seconds median, min, max over all runs, n solved).

    A run that did not solve is timed up to its step cap, which makes the median a lower
    bound on the method's median time to solve.
    """
    solved = [r for r in runs if r["solved"]]
    steps = float(np.median([r["steps"] for r in solved])) if solved else float("nan")
    cpu = [r["cpu"] for r in runs]
    return (steps, float(np.median(cpu)), min(cpu), max(cpu), len(solved))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.1])
    args = parser.parse_args()
    torch.set_num_threads(1)
    # warm-up, untimed: first calls import lazily-loaded modules (torch.optim, SB3)
    cartpole.reinforce(seed=1000, max_env_steps=2_000, show_progress=False)
    run_ppo(1000, 0.0, max_steps=512)
    header = (
        f"{'noise':>5}  {'method':20s} {'solved':>6} {'median steps':>12}  "
        f"{'CPU s median':>12} {'min':>7} {'max':>7}  {'PPO / method':>12}"
    )
    lines = []
    for noise in args.noise:
        stats = {}
        for name, method in METHODS.items():
            runs = [method(seed, noise) for seed in range(args.seeds)]
            stats[name] = summarise(runs)
            print(f"noise {noise}, {name}: {runs}", flush=True)
        ppo = stats["SB3 PPO (zoo)"]
        for name, (steps, med, lo, hi, n_solved) in stats.items():
            # PPO timed at its cap on unsolved seeds: the ratio is then a lower bound
            bound = ">=" if ppo[4] < args.seeds and n_solved == args.seeds else "  "
            lines.append(
                f"{noise:5.2f}  {name:20s} {n_solved:>3}/{args.seeds:<2} {steps:12.0f}  "
                f"{med:12.3f} {lo:7.3f} {hi:7.3f}  {bound}{ppo[1] / med:10.1f}"
            )
    print("\n" + header + "\n" + "-" * len(header))
    print("\n".join(lines))
    print(
        "median steps: over the solved seeds. CPU seconds: over all seeds, an unsolved seed timed"
        f" up to its cap (fast {FAST_MAX_STEPS}, textbook {TEXTBOOK_MAX_STEPS}, PPO"
        f" {PPO_MAX_STEPS} steps)."
    )


if __name__ == "__main__":
    main()
