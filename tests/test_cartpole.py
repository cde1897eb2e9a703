"""Chapter 1: CartPole facts, the noise wrapper, the REINFORCE pieces, learning, bad input."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from rlpractice import cartpole
from rlpractice.cartpole import (
    NoisyObservation,
    NoisyVectorObservation,
    UniformPolicy,
    actor,
    discounted_returns,
    evaluate,
    make_policy,
    reinforce,
    reinforce_loss,
)

RANDOM_RETURN = 22.0  # the uniform policy's mean return on CartPole-v1 (checked below)


@pytest.fixture(scope="module")
def fast_run():
    """One fast-variant run at a tiny budget, shared by the learning tests."""
    return reinforce(seed=0, max_env_steps=30_000, show_progress=False)


# --- the environment -------------------------------------------------------------------------


def test_cartpole_facts():
    env = gym.make("CartPole-v1")
    assert env.observation_space.shape == (4,)  # (x, x_dot, theta, theta_dot)
    assert env.action_space == gym.spaces.Discrete(2)  # 0: push left, 1: push right
    assert env.spec.max_episode_steps == 500
    assert env.unwrapped.x_threshold == 2.4
    assert env.unwrapped.theta_threshold_radians == pytest.approx(12 * math.pi / 180)
    assert env.unwrapped.theta_threshold_radians == pytest.approx(0.2095, abs=1e-4)
    env.reset(seed=0)
    _, reward, terminated, truncated, _ = env.step(1)
    assert reward == 1.0 and not terminated and not truncated


def test_termination_angle_and_position():
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    # pole at 0.2 rad falling right at 2 rad/s: after one 0.02 s step it is past 0.2095 rad
    env.unwrapped.state = np.array([0.0, 0.0, 0.2, 2.0])
    assert env.step(1)[2]
    env.reset(seed=0)
    env.unwrapped.state = np.array([0.0, 0.0, 0.2, -2.0])  # falling back: not terminated
    assert not env.step(1)[2]
    env.reset(seed=0)
    env.unwrapped.state = np.array([2.39, 1.0, 0.0, 0.0])  # cart runs past x = 2.4
    assert env.step(1)[2]


def test_truncation_at_500_steps():
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    for step in range(1, 501):
        env.unwrapped.state = np.zeros(4)  # hold the pole upright so it never terminates
        _, _, terminated, truncated, _ = env.step(step % 2)
        assert not terminated
        assert truncated == (step == 500)


def test_vector_cartpole_has_the_same_physics_as_the_single_env():
    rng = np.random.default_rng(0)
    n = 8
    venv = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    states = rng.uniform(-0.2, 0.2, size=(n, 4))
    actions = rng.integers(0, 2, size=n)
    venv.unwrapped.state = states.T.copy()
    obs, rewards, terminated, _, _ = venv.step(actions)
    for i in range(n):
        env = gym.make("CartPole-v1")
        env.reset(seed=0)
        env.unwrapped.state = states[i].copy()
        obs_i, reward_i, terminated_i, _, _ = env.step(int(actions[i]))
        np.testing.assert_allclose(obs[i], obs_i, rtol=1e-6, atol=1e-7)
        assert rewards[i] == reward_i and terminated[i] == terminated_i


def test_random_policy_return():
    returns = evaluate(UniformPolicy(), episodes=200, seed=0, greedy=False)
    assert returns.shape == (200,)
    assert 18 < returns.mean() < 26  # the known value is about 22
    assert abs(returns.mean() - RANDOM_RETURN) < 4


# --- NoisyObservation ------------------------------------------------------------------------


def _rollout(env, actions, seed):
    env.reset(seed=seed)
    seen, states, rewards, ends = [], [], [], []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        seen.append(obs)
        states.append(np.array(env.unwrapped.state, dtype=float))
        rewards.append(r)
        ends.append((term, trunc))
        if term or trunc:
            break
    return np.array(seen), np.array(states), rewards, ends


def test_noisy_observation_single_env_adds_noise_but_not_to_the_physics():
    actions = [i % 2 for i in range(200)]
    clean = _rollout(gym.make("CartPole-v1"), actions, seed=3)
    noisy = _rollout(NoisyObservation(gym.make("CartPole-v1"), std=0.1, seed=1), actions, seed=3)
    np.testing.assert_array_equal(clean[1], noisy[1])  # identical true states
    assert clean[2] == noisy[2] and clean[3] == noisy[3]  # identical rewards, ends
    noise = noisy[0] - clean[0]
    assert noise.dtype == np.float32
    assert abs(noise.mean()) < 0.05 and 0.07 < noise.std() < 0.13


def test_noisy_observation_noise_level():
    env = NoisyObservation(gym.make("CartPole-v1"), std=0.2, seed=0)
    obs, _ = env.reset(seed=0)
    noise = [obs - np.asarray(env.unwrapped.state, dtype=np.float32)]
    for i in range(2000):
        env.unwrapped.state = np.zeros(4)
        obs, *_ = env.step(i % 2)
        noise.append(obs - np.asarray(env.unwrapped.state, dtype=np.float32))
    noise = np.array(noise)
    np.testing.assert_allclose(noise.std(axis=0), 0.2, rtol=0.1)
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=0.03)


def test_noisy_observation_zero_std_changes_nothing():
    actions = [1, 0, 1, 1, 0]
    clean = _rollout(gym.make("CartPole-v1"), actions, seed=5)
    quiet = _rollout(NoisyObservation(gym.make("CartPole-v1"), std=0.0, seed=1), actions, seed=5)
    np.testing.assert_array_equal(clean[0], quiet[0])


@pytest.mark.parametrize("mode", ["sync", "vector_entry_point"])
def test_noisy_observation_on_a_vector_env(mode):
    n = 6
    clean = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode=mode)
    noisy = NoisyObservation(
        gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode=mode), std=0.1, seed=2
    )
    assert isinstance(noisy, NoisyVectorObservation)
    obs_c, _ = clean.reset(seed=4)
    obs_n, _ = noisy.reset(seed=4)
    noise = [obs_n - obs_c]
    for t in range(50):
        actions = np.full(n, t % 2)
        obs_c, r_c, term_c, trunc_c, _ = clean.step(actions)
        obs_n, r_n, term_n, trunc_n, _ = noisy.step(actions)
        np.testing.assert_array_equal(r_c, r_n)
        np.testing.assert_array_equal(term_c, term_n)
        np.testing.assert_array_equal(trunc_c, trunc_n)
        noise.append(obs_n - obs_c)
    noise = np.array(noise)
    assert noise.shape == (51, n, 4)
    assert 0.08 < noise.std() < 0.12
    assert np.abs(noise[:, 0] - noise[:, 1]).min() > 0  # independent noise per copy


def test_noisy_observation_is_reproducible():
    a = NoisyObservation(gym.make("CartPole-v1"), std=0.1, seed=7)
    b = NoisyObservation(gym.make("CartPole-v1"), std=0.1, seed=7)
    np.testing.assert_array_equal(a.reset(seed=0)[0], b.reset(seed=0)[0])
    np.testing.assert_array_equal(a.step(1)[0], b.step(1)[0])


def test_noisy_observation_rejects_bad_input():
    with pytest.raises(ValueError, match="std"):
        NoisyObservation(gym.make("CartPole-v1"), std=-0.1, seed=0)
    with pytest.raises(ValueError, match="std"):
        NoisyObservation(gym.make_vec("CartPole-v1", num_envs=2), std=float("nan"), seed=0)
    with pytest.raises(ValueError, match="Box"):
        NoisyObservation(gym.make("FrozenLake-v1"), std=0.1, seed=0)


# --- the pieces of REINFORCE -----------------------------------------------------------------


def test_discounted_returns_by_hand():
    # G_2 = 1, G_1 = 1 + 0.5 * 1 = 1.5, G_0 = 1 + 0.5 * 1.5 = 1.75
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 1.0, 1.0]), 0.5), [1.75, 1.5, 1])
    np.testing.assert_allclose(discounted_returns(np.array([0.0, 0.0, 2.0]), 0.9), [1.62, 1.8, 2])
    # two episodes side by side, the second one step long (zero padding after its end)
    batch = discounted_returns(np.array([[1.0, 1.0], [1.0, 0.0], [1.0, 0.0]]), 0.5)
    np.testing.assert_allclose(batch, [[1.75, 1.0], [1.5, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(discounted_returns(np.ones(4), 1.0), [4, 3, 2, 1])


def test_discounted_returns_rejects_bad_gamma():
    with pytest.raises(ValueError, match="gamma"):
        discounted_returns(np.ones(3), 1.5)


def test_loss_is_the_reinforce_surrogate():
    torch.manual_seed(0)
    logits = torch.randn(5, 2, requires_grad=True)
    actions = torch.tensor([0, 1, 1, 0, 1])
    advantages = torch.tensor([1.0, -2.0, 0.5, 3.0, -1.0])
    loss = reinforce_loss(logits, actions, advantages)
    probs = torch.softmax(logits, dim=1).detach()
    log_pi = torch.log(probs[torch.arange(5), actions])
    assert loss.item() == pytest.approx(-(log_pi * advantages).mean().item(), rel=1e-6)
    loss.backward()
    # d/dlogits of -A * log softmax(logits)[a] is -A * (onehot(a) - probs), averaged over 5
    onehot = torch.nn.functional.one_hot(actions, 2).float()
    expected = -(advantages[:, None] * (onehot - probs)) / 5
    torch.testing.assert_close(logits.grad, expected)


def test_loss_treats_advantages_as_constants():
    logits = torch.zeros(3, 2, requires_grad=True)
    advantages = torch.ones(3, requires_grad=True)
    reinforce_loss(logits, torch.tensor([0, 1, 0]), advantages).backward()
    assert advantages.grad is None


def test_policy_shapes_and_numpy_actor_match_torch():
    policy = make_policy(hidden=16)
    with torch.no_grad():  # make the output layer matter, so greedy actions vary
        policy[2].weight.normal_()
    obs = np.random.default_rng(0).normal(size=(256, 4)).astype(np.float32)
    logits = policy(torch.from_numpy(obs))
    assert logits.shape == (256, 2) and logits.dtype == torch.float32
    greedy = actor(policy, greedy=True)(obs)
    np.testing.assert_array_equal(greedy, logits.argmax(dim=1).numpy())
    # sampled actions follow pi(right|s): compare frequencies on one repeated observation
    one = np.repeat(obs[:1], 20_000, axis=0)
    sampled = actor(policy, greedy=False, rng=np.random.default_rng(1))(one)
    p_right = torch.softmax(logits[0], dim=0)[1].item()
    assert abs(sampled.mean() - p_right) < 0.015


def test_actor_accepts_any_module():
    class Right(torch.nn.Module):
        def forward(self, obs):
            return torch.tensor([[0.0, 1.0]]).repeat(len(obs), 1)

    assert actor(Right(), greedy=True)(np.zeros((3, 4), np.float32)).tolist() == [1, 1, 1]
    assert evaluate(Right(), episodes=3, seed=0).max() < 20  # always right: falls fast


# --- learning ----------------------------------------------------------------------------------


def test_fast_reinforce_beats_random_by_a_margin(fast_run):
    returns = evaluate(fast_run.policy, episodes=20, seed=123)
    assert returns.mean() > 5 * RANDOM_RETURN
    late = np.mean(fast_run.episode_returns[-32:])
    early = np.mean(fast_run.episode_returns[:32])
    assert late > 3 * early


def test_textbook_reinforce_learns():
    result = reinforce(
        seed=0, max_env_steps=8_000, num_envs=1, baseline=None, lr=0.01, show_progress=False
    )
    assert result.updates == len(result.episode_returns)  # one episode per update
    assert evaluate(result.policy, episodes=20, seed=5).mean() > 3 * RANDOM_RETURN


def test_train_result_bookkeeping(fast_run):
    r = fast_run
    assert r.env_steps >= 30_000
    assert len(r.episode_returns) == len(r.episode_end_steps) == 32 * r.updates
    assert np.all(np.diff(r.episode_end_steps) >= 0)  # in the order the episodes ended
    assert max(r.episode_end_steps) <= r.env_steps
    # every step earns +1, so the returns cannot add up to more than the steps taken
    assert sum(r.episode_returns) <= r.env_steps
    # exact accounting: each update plays its 32 episodes side by side until the longest ends
    # (its return, +1 a step), and every copy is stepped that often, ended or not
    batches = np.array(r.episode_returns).reshape(r.updates, 32)
    np.testing.assert_array_equal(batches, np.sort(batches, axis=1))  # recorded in end order
    assert r.env_steps == 32 * batches.max(axis=1).sum()
    starts = np.concatenate([[0], np.cumsum(32 * batches.max(axis=1))[:-1]])
    ends = np.array(r.episode_end_steps).reshape(r.updates, 32)
    np.testing.assert_array_equal(ends, starts[:, None] + 32 * batches)
    assert all(1 <= g <= 500 for g in r.episode_returns)
    assert not r.solved and r.cpu_seconds > 0 and r.wall_seconds > 0


def test_target_return_stops_early():
    result = reinforce(seed=0, max_env_steps=300_000, target_return=200, show_progress=False)
    assert result.solved and result.solved_at_step == result.env_steps
    assert result.env_steps < 300_000
    assert result.eval_returns[-1] >= 200
    assert evaluate(result.policy, episodes=20, seed=9).mean() > 5 * RANDOM_RETURN


def test_target_return_not_reached_within_budget():
    result = reinforce(seed=0, max_env_steps=1_000, target_return=475, show_progress=False)
    assert not result.solved and result.solved_at_step is None
    assert result.env_steps >= 1_000


def test_noisy_training_runs_and_learns():
    result = reinforce(seed=1, max_env_steps=30_000, obs_noise_std=0.1, show_progress=False)
    noisy_eval = evaluate(result.policy, episodes=20, seed=3, obs_noise_std=0.1)
    # 3x random is not enough here: the untrained seed-1 network, played greedily, already
    # averages about 72 on these episodes (a fixed state feedback can balance for a while)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(1)
        untrained = evaluate(make_policy(), episodes=20, seed=3, obs_noise_std=0.1).mean()
    assert noisy_eval.mean() > 3 * RANDOM_RETURN
    assert noisy_eval.mean() > 10 * RANDOM_RETURN and noisy_eval.mean() > 2 * untrained


def test_repeatable_for_a_seed_and_different_across_seeds():
    a = reinforce(seed=3, max_env_steps=3_000, show_progress=False)
    b = reinforce(seed=3, max_env_steps=3_000, show_progress=False)
    c = reinforce(seed=4, max_env_steps=3_000, show_progress=False)
    assert a.episode_returns == b.episode_returns and a.env_steps == b.env_steps
    for p, q in zip(a.policy.parameters(), b.policy.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    assert a.episode_returns != c.episode_returns
    np.testing.assert_array_equal(
        evaluate(a.policy, episodes=5, seed=1), evaluate(a.policy, episodes=5, seed=1)
    )


def test_training_leaves_global_state_alone():
    threads = torch.get_num_threads()
    torch.manual_seed(42)
    expected = torch.rand(3)
    torch.manual_seed(42)
    reinforce(seed=0, max_env_steps=500, show_progress=False)
    torch.testing.assert_close(torch.rand(3), expected)
    assert torch.get_num_threads() == threads


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"obs_noise_std": -0.1}, "obs_noise_std"),
        ({"num_envs": 0}, "num_envs"),
        ({"baseline": "critic"}, "baseline"),
        ({"num_envs": 1, "baseline": "batch-mean"}, "num_envs >= 2"),
        ({"target_return": float("inf")}, "target_return"),
        ({"max_env_steps": 0}, "max_env_steps"),
        ({"lr": 0.0}, "lr"),
        ({"hidden": 0}, "hidden"),
        ({"gamma": 1.2}, "gamma"),
        ({"eval_episodes": 0}, "eval_episodes"),
        ({"eval_fraction": 2.0}, "eval_fraction"),
        ({"eval_interval": -1}, "eval_interval"),
        ({"env_id": "MountainCar-v0"}, "env_id"),
        ({"env_id": "Acrobot-v1"}, "env_id"),
    ],
)
def test_reinforce_rejects_bad_input(kwargs, name):
    args = {"seed": 0, "max_env_steps": 100, "show_progress": False, **kwargs}
    with pytest.raises(ValueError, match=name):
        reinforce(**args)


def test_evaluate_rejects_bad_input():
    policy = make_policy()
    with pytest.raises(ValueError, match="episodes"):
        evaluate(policy, episodes=0, seed=0)
    with pytest.raises(ValueError, match="obs_noise_std"):
        evaluate(policy, episodes=2, seed=0, obs_noise_std=-1)
    with pytest.raises(ValueError, match="env_id"):
        evaluate(policy, episodes=2, seed=0, env_id="MountainCar-v0")
    with pytest.raises(ValueError, match="rng"):
        actor(policy, greedy=False)


# --- the chapter's headless run ----------------------------------------------------------------


def test_cli_run_at_tiny(tmp_path):
    from rlpractice.cli import run_chapter

    metrics = run_chapter("cartpole", budget="tiny", seed=0, out=tmp_path)
    saved = (tmp_path / "metrics.json").read_text()
    for key in ("random_return", "textbook", "fast", "noise_study", "figures"):
        assert key in metrics and key in saved
    assert metrics["fast"]["greedy_return_mean"] > 3 * metrics["random_return"]
    assert set(metrics["noise_study"]) >= {"0.0", "0.1"}
    assert len(metrics["figures"]) >= 2
    for name in metrics["figures"]:
        assert (tmp_path / name).stat().st_size > 1000
    assert cartpole.ENV_ID == metrics["env_id"]
