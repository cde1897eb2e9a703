"""Chapter 1: balancing CartPole-v1 with REINFORCE (Williams 1992), with and without noisy eyes.

The policy is a small network from observations `(n, 4)` float32 to action logits `(n, 2)`.
`reinforce` trains it with the policy-gradient surrogate `-(log pi(a|s) * advantage).mean()`:
with `num_envs=1, baseline=None` it is the textbook algorithm (one episode per update, normalised
discounted returns); with many vector environments and the per-time-step batch-mean baseline it is
the fast variant (the defaults). `NoisyObservation` adds Gaussian noise to what the agent sees,
never to the state that drives the physics.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import VectorEnv, VectorObservationWrapper
from torch import nn

from rlpractice.nb import progress
from rlpractice.repro import make_rng, spawn_seeds

ENV_ID = "CartPole-v1"
OBS_DIM, N_ACTIONS = 4, 2
BASELINES = ("batch-mean", None)
EVAL_FRACTION = 0.3  # check the target once recent training returns reach this share of it


def _check_std(std: float, name: str) -> float:
    if not np.isfinite(std) or std < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {std!r}")
    return float(std)


def _check_box(space: gym.Space) -> None:
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"NoisyObservation needs a Box observation space, got {space}")


def _with_noise(obs: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    return (obs + rng.normal(0.0, std, size=obs.shape)).astype(obs.dtype)


class NoisyObservation(gym.ObservationWrapper):
    """The agent sees `obs + N(0, std^2)` noise, drawn independently per coordinate and step.

    Only the returned observation changes: the environment's own state, and so the physics, the
    rewards and the termination test, stay exact. Given a vector environment it returns the
    batched twin, `NoisyVectorObservation`, which draws all `(num_envs, obs_dim)` noise at once.
    """

    def __new__(cls, env, std: float, seed: int | None = None):
        if isinstance(env, VectorEnv):
            return NoisyVectorObservation(env, std, seed)
        return super().__new__(cls)

    def __init__(self, env: gym.Env, std: float, seed: int | None = None):
        super().__init__(env)
        _check_box(env.observation_space)
        self.std = _check_std(std, "std")
        self.rng = make_rng(seed)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return _with_noise(observation, self.std, self.rng)


class NoisyVectorObservation(VectorObservationWrapper):
    """`NoisyObservation` for a `gymnasium.vector.VectorEnv`: observations `(num_envs, obs_dim)`."""

    def __init__(self, env: VectorEnv, std: float, seed: int | None = None):
        super().__init__(env)
        _check_box(env.single_observation_space)
        self.std = _check_std(std, "std")
        self.rng = make_rng(seed)

    def observations(self, observations: np.ndarray) -> np.ndarray:
        return _with_noise(observations, self.std, self.rng)


def make_policy(hidden: int = 64) -> nn.Module:
    """pi(a|s) as logits: Linear(4, hidden) - tanh - Linear(hidden, 2).

    The output layer starts near zero so that the first policy is close to uniform, which keeps
    early episodes exploratory and the first gradients small.
    """
    if hidden < 1:
        raise ValueError(f"hidden must be >= 1, got {hidden}")
    policy = nn.Sequential(nn.Linear(OBS_DIM, hidden), nn.Tanh(), nn.Linear(hidden, N_ACTIONS))
    with torch.no_grad():
        policy[2].weight.mul_(0.01)
        policy[2].bias.zero_()
    return policy


class UniformPolicy(nn.Module):
    """The random policy: zero logits, so pi(left|s) = pi(right|s) = 1/2 (use greedy=False)."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], N_ACTIONS)


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma * G_{t+1}, backwards along axis 0.

    `rewards`: (T,) for one episode or (T, n) for n episodes padded with zeros after their end
    (padding adds nothing to the returns of the steps before it). Returns the same shape.
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    rewards = np.asarray(rewards, dtype=np.float64)
    returns = np.empty_like(rewards)
    running = np.zeros(rewards.shape[1:])
    for t in reversed(range(len(rewards))):
        running = rewards[t] + gamma * running
        returns[t] = running
    return returns


def reinforce_loss(
    logits: torch.Tensor, actions: torch.Tensor, advantages: torch.Tensor
) -> torch.Tensor:
    """The REINFORCE surrogate `-(log pi(a_t|s_t) * A_t).mean()`.

    `logits`: (m, 2); `actions`: (m,) int64; `advantages`: (m,), treated as constants. Its
    gradient is minus the sample mean of `grad log pi(a_t|s_t) * A_t`, the policy-gradient estimate.
    """
    log_pi = torch.log_softmax(logits, dim=-1).gather(1, actions[:, None]).squeeze(1)
    return -(log_pi * advantages.detach()).mean()


def _check_env(env_id: str) -> None:
    env = gym.make(env_id)
    obs_space, act_space = env.observation_space, env.action_space
    env.close()
    if not (
        isinstance(obs_space, gym.spaces.Box)
        and obs_space.shape == (OBS_DIM,)
        and isinstance(act_space, gym.spaces.Discrete)
        and act_space.n == N_ACTIONS
    ):
        raise ValueError(
            f"env_id {env_id!r} does not look like CartPole: the policy needs observations of "
            f"shape ({OBS_DIM},) and {N_ACTIONS} discrete actions, got {obs_space} and {act_space}"
        )


def _make_envs(env_id: str, n: int, obs_noise_std: float, seed: int, mode: str) -> VectorEnv:
    if mode == "auto":
        # gymnasium's batched CartPole costs one numpy call per step for all n copies; the
        # "sync" loop over n single environments is cheaper only for very few copies
        mode = "vector_entry_point" if n >= 4 and env_id == ENV_ID else "sync"
    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode)
    if obs_noise_std > 0:
        envs = NoisyObservation(envs, obs_noise_std, seed)
    return envs


def actor(
    policy: nn.Module, *, greedy: bool, rng: np.random.Generator | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """A function from observations `(n, 4)` to actions `(n,)` int64 (0 = left, 1 = right).

    `greedy=True` takes the most likely action, otherwise actions are sampled from pi(a|s) with
    `rng`. Acting needs no autograd graph (the update recomputes log pi in one batched pass), so
    for a `make_policy` network the forward pass runs in NumPy on views of the same weights: on
    batches this small, torch's per-call overhead costs many times the arithmetic. The views
    share memory with the parameters, so the actor follows the optimizer's in-place updates.
    """
    if not greedy and rng is None:
        raise ValueError("rng is required when greedy=False")
    if _is_mlp(policy):
        w1, b1, w2, b2 = (
            t.detach().numpy()
            for t in (policy[0].weight, policy[0].bias, policy[2].weight, policy[2].bias)
        )

        def gap_of(obs: np.ndarray) -> np.ndarray:  # log pi(right|s) - log pi(left|s)
            return np.tanh(obs @ w1.T + b1) @ (w2[1] - w2[0]) + (b2[1] - b2[0])
    else:

        def gap_of(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                logits = policy(torch.as_tensor(obs, dtype=torch.float32)).numpy()
            return logits[:, 1] - logits[:, 0]

    def act(obs: np.ndarray) -> np.ndarray:
        gap = gap_of(obs)
        if greedy:
            return (gap > 0).astype(np.int64)
        # a < pi(right|s) for a ~ U(0, 1), written as log(a / (1 - a)) < gap
        u = rng.random(len(gap))
        return (np.log(u / (1.0 - u)) < gap).astype(np.int64)

    return act


def _is_mlp(policy: nn.Module) -> bool:
    return (
        isinstance(policy, nn.Sequential)
        and len(policy) == 3
        and isinstance(policy[0], nn.Linear)
        and isinstance(policy[1], nn.Tanh)
        and isinstance(policy[2], nn.Linear)
    )


def play_episodes(
    envs: VectorEnv,
    act: Callable[[np.ndarray], np.ndarray],
    *,
    seed: int | None,
    target_total: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One episode in each of the `n` environments of `envs`, played side by side.

    Returns (obs (T, n, obs_dim), actions (T, n), rewards (T, n), alive (T, n) bool), where T is
    the number of vector steps taken. Environments that ended early keep being stepped
    (gymnasium resets them) until the last one ends; `alive` masks those steps out and their
    rewards are zeroed. With `target_total`, play stops as soon as the sum of the n returns can
    no longer reach it, so a failed evaluation costs little.
    """
    n = envs.num_envs
    obs, _ = envs.reset(seed=seed)
    obs_buf, act_buf, rew_buf, alive_buf = [], [], [], []
    alive = np.ones(n, dtype=bool)
    total = 0.0
    max_steps = envs.spec.max_episode_steps if envs.spec else None
    while alive.any():
        actions = act(obs)
        obs_buf.append(obs)
        act_buf.append(actions)
        alive_buf.append(alive.copy())
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        rewards = rewards * alive
        rew_buf.append(rewards)
        alive &= ~(terminated | truncated)
        if target_total is not None and max_steps is not None:
            total += rewards.sum()
            if total + alive.sum() * (max_steps - len(rew_buf)) < target_total:
                break
    return np.stack(obs_buf), np.stack(act_buf), np.stack(rew_buf), np.stack(alive_buf)


def evaluate(
    policy: nn.Module,
    *,
    episodes: int,
    seed: int,
    obs_noise_std: float = 0.0,
    greedy: bool = True,
    env_id: str = ENV_ID,
    vectorization_mode: str = "auto",
) -> np.ndarray:
    """Returns of `episodes` fresh episodes, shape (episodes,), played side by side.

    `greedy=True` takes the most likely action; `False` samples from pi(a|s).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    _check_std(obs_noise_std, "obs_noise_std")
    _check_env(env_id)
    env_seed, noise_seed, action_seed = spawn_seeds(seed, 3)
    envs = _make_envs(env_id, episodes, obs_noise_std, noise_seed, vectorization_mode)
    try:
        act = actor(policy, greedy=greedy, rng=make_rng(action_seed))
        _, _, rewards, _ = play_episodes(envs, act, seed=env_seed)
    finally:
        envs.close()
    return rewards.sum(axis=0)


@dataclass
class TrainResult:
    """What `reinforce` returns: the policy and the numbers a learning curve or a table needs.

    `policy` maps float32 observations `(n, 4)` to logits `(n, 2)`. `episode_returns[k]` is
    the return of the k-th training episode to end and `episode_end_steps[k]` (non-decreasing)
    the training env steps counted when it ended. `env_steps` counts every training
    environment step; evaluation steps are not counted, but their CPU time is part of
    `cpu_seconds` (process time) and `wall_seconds`. `solved` is True when the greedy policy
    reached `target_return` over `eval_episodes` fresh episodes, at env step `solved_at_step`;
    `eval_returns` lists the greedy mean of every check made, `updates` the gradient steps.
    """

    policy: nn.Module
    env_steps: int
    episode_returns: list[float]
    episode_end_steps: list[int]
    wall_seconds: float
    cpu_seconds: float
    solved: bool = False
    solved_at_step: int | None = None
    eval_returns: list[float] = field(default_factory=list)
    updates: int = 0


def reinforce(
    *,
    seed: int,
    max_env_steps: int,
    num_envs: int = 32,
    hidden: int = 64,
    lr: float = 0.05,
    gamma: float = 0.99,
    baseline: str | None = "batch-mean",
    obs_noise_std: float = 0.0,
    target_return: float | None = None,
    eval_episodes: int = 20,
    eval_fraction: float = EVAL_FRACTION,
    eval_interval: int = 1_000,
    env_id: str = ENV_ID,
    vectorization_mode: str = "auto",
    show_progress: bool = True,
) -> TrainResult:
    """REINFORCE on CartPole: play `num_envs` full episodes, then take one gradient step.

    Advantages: the discounted returns G_t, minus the mean G_t over the batch's episodes at the
    same time step t (`baseline="batch-mean"`, with ended episodes counting G_t = 0), or minus the
    batch's overall mean (`baseline=None`, i.e. normalised returns); then divided by their std.
    Training stops at `max_env_steps` or, with `target_return`, when the greedy policy's mean
    return over `eval_episodes` fresh episodes reaches it. That check runs only once the recent
    training returns reach `eval_fraction * target_return`, at most once per `eval_interval`
    training env steps, and a check that can no longer pass stops early, so checking stays a
    small part of the CPU time.
    """
    if max_env_steps < 1:
        raise ValueError(f"max_env_steps must be >= 1, got {max_env_steps}")
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if baseline not in BASELINES:
        raise ValueError(f"baseline must be one of {BASELINES}, got {baseline!r}")
    if baseline == "batch-mean" and num_envs < 2:
        # with one episode the per-step batch mean is the return itself: every advantage is 0
        raise ValueError(
            'baseline="batch-mean" needs num_envs >= 2 (one episode is its own mean, so every'
            " advantage would be 0); use baseline=None for the one-episode textbook variant"
        )
    if lr <= 0:
        raise ValueError(f"lr must be > 0, got {lr}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    if eval_episodes < 1:
        raise ValueError(f"eval_episodes must be >= 1, got {eval_episodes}")
    if eval_interval < 0:
        raise ValueError(f"eval_interval must be >= 0, got {eval_interval}")
    if not 0.0 <= eval_fraction <= 1.0:
        raise ValueError(f"eval_fraction must be in [0, 1], got {eval_fraction}")
    if target_return is not None and not np.isfinite(target_return):
        raise ValueError(f"target_return must be a finite number or None, got {target_return}")
    if hidden < 1:  # checked before torch's thread count changes, so an error leaves it alone
        raise ValueError(f"hidden must be >= 1, got {hidden}")
    _check_std(obs_noise_std, "obs_noise_std")
    _check_env(env_id)

    wall0, cpu0 = time.perf_counter(), time.process_time()
    env_seed, noise_seed, action_seed, eval_seed = spawn_seeds(seed, 4)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny matrices: extra threads only add synchronisation
    with torch.random.fork_rng(devices=[]):  # seed the initial weights, leave torch's RNG as is
        torch.manual_seed(seed)
        policy = make_policy(hidden)
    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    act = actor(policy, greedy=False, rng=make_rng(action_seed))
    greedy_act = actor(policy, greedy=True)
    envs = _make_envs(env_id, num_envs, obs_noise_std, noise_seed, vectorization_mode)
    eval_envs = _make_envs(env_id, eval_episodes, obs_noise_std, noise_seed + 1, vectorization_mode)
    eval_rng = make_rng(eval_seed)
    result = TrainResult(policy, 0, [], [], 0.0, 0.0)
    recent = max(num_envs, 10)  # episodes behind the "recent training return"
    bar = progress(total=max_env_steps, disable=not show_progress, unit="step", desc="REINFORCE")
    try:
        next_seed, last_check = env_seed, -eval_interval
        while result.env_steps < max_env_steps:
            obs, actions, rewards, alive = play_episodes(envs, act, seed=next_seed)
            steps = len(rewards)
            next_seed = None  # seeded once; later resets continue the environments' own RNGs
            start = result.env_steps
            result.env_steps += steps * num_envs
            bar.update(steps * num_envs)
            lengths = alive.sum(axis=0)
            ended = np.argsort(lengths, kind="stable")  # record episodes in the order they ended
            result.episode_returns += rewards.sum(axis=0)[ended].tolist()
            result.episode_end_steps += (start + lengths[ended] * num_envs).tolist()

            returns = discounted_returns(rewards, gamma)
            if baseline == "batch-mean":
                advantages = returns - returns.mean(axis=1, keepdims=True)
            else:
                advantages = returns - returns[alive].mean()
            advantages = advantages[alive]
            advantages /= advantages.std() + 1e-8
            logits = policy(torch.from_numpy(obs[alive]))
            loss = reinforce_loss(
                logits, torch.from_numpy(actions[alive]), torch.from_numpy(advantages).float()
            )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            result.updates += 1

            if (
                target_return is not None
                and result.env_steps - last_check >= eval_interval
                and np.mean(result.episode_returns[-recent:]) >= eval_fraction * target_return
            ):
                last_check = result.env_steps
                _, _, eval_rewards, _ = play_episodes(
                    eval_envs,
                    greedy_act,
                    seed=int(eval_rng.integers(2**31)),
                    target_total=target_return * eval_episodes,
                )
                mean_return = float(eval_rewards.sum(axis=0).mean())
                result.eval_returns.append(mean_return)
                if mean_return >= target_return:
                    result.solved, result.solved_at_step = True, result.env_steps
                    break
    finally:
        bar.close()
        envs.close()
        eval_envs.close()
        torch.set_num_threads(threads)
    result.wall_seconds = time.perf_counter() - wall0
    result.cpu_seconds = time.process_time() - cpu0
    return result
