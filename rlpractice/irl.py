"""Planning and inverse RL on tabular MDPs: value iteration (hard and soft), Ng & Russell's LP IRL
(known policy, section 3; sampled trajectories, section 5), maximum causal entropy IRL, and EVD.

`P[a, s, s_next]` is the (n_actions, n_states, n_states) transition tensor and `reward` a state
reward (n_states,) collected at every time step in the state occupied, so a policy's value is
`V = R + gamma * P_pi V` (Ng & Russell's notation). A demonstration is a 1-D array of states.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog, minimize

from rlpractice.gridworld import check_transitions, sample_trajectories, validate_demos
from rlpractice.nb import progress
from rlpractice.repro import make_rng


def _check_gamma(gamma: float, *, allow_one: bool = False) -> float:
    upper_ok = gamma <= 1.0 if allow_one else gamma < 1.0
    if not (0.0 <= gamma and upper_ok):
        raise ValueError(f"gamma must lie in [0, 1{']' if allow_one else ')'}, got {gamma!r}")
    return float(gamma)


def _check_reward(reward: np.ndarray, n_states: int, name: str = "reward") -> np.ndarray:
    reward = np.asarray(reward, dtype=float)
    if reward.shape != (n_states,) or not np.all(np.isfinite(reward)):
        raise ValueError(
            f"{name} must be a finite array of shape ({n_states},), got {reward.shape}"
        )
    return reward


def _stacked(P: np.ndarray) -> sp.csr_matrix:
    """P as one sparse (n_actions * n_states, n_states) matrix, row a * n_states + s."""
    n_actions, n_states, _ = P.shape
    return sp.csr_matrix(P.reshape(n_actions * n_states, n_states))


def _bellman_fixed_point(P, reward, gamma, backup, tol: float, max_iters: int):
    """Iterate V <- backup(Q), Q = R + gamma P V, until the change is below `tol`; returns
    V (n_states,) and the final Q (n_states, n_actions)."""
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    reward = _check_reward(reward, n_states)
    gamma = _check_gamma(gamma)
    if tol <= 0 or max_iters < 1:
        raise ValueError(
            f"tol must be > 0 and max_iters >= 1, got tol={tol}, max_iters={max_iters}"
        )
    Ps = _stacked(P)

    def q_of(V: np.ndarray) -> np.ndarray:
        return reward[:, None] + gamma * (Ps @ V).reshape(n_actions, n_states).T

    V = np.zeros(n_states)
    for _ in range(max_iters):
        V_new = backup(q_of(V))
        done = np.max(np.abs(V_new - V)) < tol
        V = V_new
        if done:
            break
    return V, q_of(V)


def value_iteration(
    P: np.ndarray, reward: np.ndarray, gamma: float, *, tol: float = 1e-10, max_iters: int = 100_000
) -> tuple[np.ndarray, np.ndarray]:
    """Bellman optimality backups V <- max_a [R + gamma P_a V] until the change is below `tol`.

    Returns V (n_states,) and the greedy policy (n_states,) of action indices (first maximiser).
    """
    V, Q = _bellman_fixed_point(P, reward, gamma, lambda Q: Q.max(axis=1), tol, max_iters)
    return V, Q.argmax(axis=1)


def q_values(P: np.ndarray, reward: np.ndarray, V: np.ndarray, gamma: float) -> np.ndarray:
    """Q[s, a] = R(s) + gamma * sum_s' P[a, s, s'] V(s'), shape (n_states, n_actions)."""
    return reward[:, None] + gamma * np.einsum("ast,t->sa", P, V)


def policy_matrix(policy: np.ndarray, n_actions: int) -> np.ndarray:
    """A deterministic policy (n_states,) as probabilities (n_states, n_actions); a stochastic
    one passes through."""
    policy = np.asarray(policy)
    if policy.ndim == 1:
        if policy.min() < 0 or policy.max() >= n_actions:
            raise ValueError(f"policy holds actions outside [0, {n_actions})")
        return np.eye(n_actions)[policy]
    return policy.astype(float)


def policy_evaluation(
    P: np.ndarray, policy: np.ndarray, reward: np.ndarray, gamma: float
) -> np.ndarray:
    """Exact V^pi = (I - gamma P_pi)^-1 R by a sparse solve; `policy` is (n_states,) or
    (n_states, n_actions). Returns (n_states,)."""
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    reward = _check_reward(reward, n_states)
    gamma = _check_gamma(gamma)
    pi = policy_matrix(policy, n_actions)
    if pi.shape != (n_states, n_actions):
        raise ValueError(f"policy must have shape ({n_states},) or ({n_states}, {n_actions})")
    P_pi = sp.csr_matrix(np.einsum("sa,ast->st", pi, P))
    return sp.linalg.spsolve(sp.identity(n_states, format="csc") - gamma * P_pi.tocsc(), reward)


def _logsumexp_rows(Q: np.ndarray) -> np.ndarray:
    m = Q.max(axis=1)
    return m + np.log(np.exp(Q - m[:, None]).sum(axis=1))


def soft_value_iteration(
    P: np.ndarray, reward: np.ndarray, gamma: float, *, tol: float = 1e-10, max_iters: int = 100_000
) -> tuple[np.ndarray, np.ndarray]:
    """Discounted soft Bellman backups V <- log sum_a exp(R + gamma P_a V) to a fixed point.

    Returns V (n_states,) and the stochastic policy pi(a|s) = exp(Q - V), (n_states, n_actions).
    """
    V, Q = _bellman_fixed_point(P, reward, gamma, _logsumexp_rows, tol, max_iters)
    return V, np.exp(Q - _logsumexp_rows(Q)[:, None])


def _soft_backward(Ps: sp.csr_matrix, reward: np.ndarray, horizon: int):
    """`soft_backward_pass` on the stacked sparse P, with the policy laid out (H, A, S) so that
    the forward pass multiplies it without a transpose."""
    n_states = Ps.shape[1]
    n_actions = Ps.shape[0] // n_states
    V = np.empty((horizon + 1, n_states))
    policy = np.empty((horizon, n_actions, n_states))
    V[horizon] = reward
    for t in reversed(range(horizon)):
        Q = reward + (Ps @ V[t + 1]).reshape(n_actions, n_states)
        Q_max = Q.max(axis=0)
        # one exp serves both the log-sum-exp and the policy
        np.exp(Q - Q_max, out=policy[t])
        total = policy[t].sum(axis=0)
        V[t] = Q_max + np.log(total)
        policy[t] /= total
    return V, policy


def _forward(PsT: sp.csr_matrix, policy: np.ndarray, start_dist: np.ndarray) -> np.ndarray:
    horizon, _, n_states = policy.shape
    d = np.empty((horizon + 1, n_states))
    d[0] = start_dist
    for t in range(horizon):
        d[t + 1] = PsT @ (policy[t] * d[t]).ravel()
    return d


def _successor_table(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each state, the states any action can reach, and each action's probability of them.

    Returns successors (S, K) and probs (A, S, K), K the most successors of any state (4 on a
    grid), padded with the state itself at probability 0. One gather of V[successors[s]] then
    serves all actions of s, which is what makes the compiled passes fast."""
    n_actions, n_states, _ = P.shape
    reach = P.max(axis=0) > 0
    K = int(reach.sum(axis=1).max())
    successors = np.repeat(np.arange(n_states)[:, None], K, axis=1)
    for s in range(n_states):
        nxt = np.flatnonzero(reach[s])
        successors[s, : len(nxt)] = nxt
    probs = np.take_along_axis(P, np.broadcast_to(successors, (n_actions, n_states, K)), axis=2)
    probs[:, reach.sum(axis=1)[:, None] <= np.arange(K)] = 0.0
    return successors, np.ascontiguousarray(probs)


@numba.njit(cache=True)
def _soft_passes_compiled(successors, probs, reward, start_dist, horizon):
    """`soft_backward_pass` then `expected_visitation`, fused, over the successor table of
    `_successor_table`. The same arithmetic as the numpy versions (a test checks they agree);
    compiled because maxent_irl runs both passes hundreds of times.
    Returns V (H + 1, S), policy (H, A, S) and the visitation counts D (S,)."""
    n_actions, n_states, K = probs.shape
    V = np.empty((horizon + 1, n_states))
    policy = np.empty((horizon, n_actions, n_states))
    V[horizon] = reward
    Q = np.empty(n_actions)
    v_next = np.empty(K)
    for t in range(horizon - 1, -1, -1):
        for s in range(n_states):
            for k in range(K):
                v_next[k] = V[t + 1, successors[s, k]]
            q_max = -np.inf
            for a in range(n_actions):
                q = reward[s]
                for k in range(K):
                    q += probs[a, s, k] * v_next[k]
                Q[a] = q
                q_max = max(q_max, q)
            total = 0.0
            for a in range(n_actions):
                Q[a] = np.exp(Q[a] - q_max)
                total += Q[a]
            V[t, s] = q_max + np.log(total)
            for a in range(n_actions):
                policy[t, a, s] = Q[a] / total
    d = start_dist.copy()
    D = start_dist.copy()
    mix = np.empty(K)
    for t in range(horizon):
        d_next = np.zeros(n_states)
        for s in range(n_states):
            if d[s] == 0.0:
                continue
            mix[:] = 0.0
            for a in range(n_actions):
                w = policy[t, a, s] * d[s]
                for k in range(K):
                    mix[k] += w * probs[a, s, k]
            for k in range(K):
                d_next[successors[s, k]] += mix[k]
        d = d_next
        D += d
    return V, policy, D


def soft_backward_pass(
    P: np.ndarray | sp.csr_matrix, reward: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon soft Bellman backups of maximum causal entropy (Ziebart 2010).

    A trajectory holds states s_0..s_H and earns sum_t R(s_t). V_H = R; for t < H,
    Q_t(s, a) = R(s) + sum_s' P[a, s, s'] V_{t+1}(s') and V_t = log sum_a exp Q_t.
    `P` is the dense tensor or its stacked sparse form. Returns V (H + 1, n_states) and the
    time-indexed policy pi_t(a|s) = exp(Q_t - V_t), shape (H, n_states, n_actions).
    """
    Ps = P if sp.issparse(P) else _stacked(check_transitions(P))
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
    V, policy = _soft_backward(Ps, _check_reward(reward, Ps.shape[1]), int(horizon))
    return V, policy.transpose(0, 2, 1)


def expected_visitation(
    P: np.ndarray | sp.csr_matrix, policy: np.ndarray, start_dist: np.ndarray
) -> np.ndarray:
    """State distribution at each step under a time-indexed policy (H, n_states, n_actions):
    d_0 = start_dist, d_{t+1}(s') = sum_{s,a} d_t(s) pi_t(a|s) P[a, s, s'] (exact for any
    stochastic dynamics: every successor gets its probability, not only the likeliest one).
    Returns d (H + 1, n_states); its sum over t is the expected visitation count."""
    Ps = P if sp.issparse(P) else _stacked(check_transitions(P))
    n_states = Ps.shape[1]
    policy = np.asarray(policy, dtype=float)
    if policy.ndim != 3 or policy.shape[1:] != (n_states, Ps.shape[0] // n_states):
        raise ValueError(f"policy must have shape (H, {n_states}, n_actions), got {policy.shape}")
    start_dist = np.asarray(start_dist, dtype=float)
    if start_dist.shape != (n_states,) or not np.isclose(start_dist.sum(), 1.0):
        raise ValueError(f"start_dist must be a distribution of shape ({n_states},)")
    # the stacked rows are a * n_states + s, so the policy goes in action-major
    return _forward(Ps.T.tocsr(), policy.transpose(0, 2, 1), start_dist)


def _demo_array(P: np.ndarray, demos, horizon: int | None) -> np.ndarray:
    """Demonstrations as an (m, H + 1) array. Shorter ones that end in an absorbing state are
    padded with that state (the rest of the trajectory stays there); other unequal lengths are
    rejected, since MaxEnt IRL here models a fixed horizon."""
    demos = validate_demos(P, demos)
    lengths = [len(d) for d in demos]
    H = max(lengths) - 1 if horizon is None else int(horizon)
    if H < 1:
        raise ValueError(f"horizon must be >= 1, got {H}")
    absorbing = np.all(np.isclose(P[:, np.arange(P.shape[1]), np.arange(P.shape[1])], 1.0), axis=0)
    rows = []
    for i, demo in enumerate(demos):
        if len(demo) > H + 1:
            raise ValueError(f"demos[{i}] has {len(demo)} states, more than horizon + 1 = {H + 1}")
        if len(demo) < H + 1:
            if not absorbing[demo[-1]]:
                raise ValueError(
                    f"demos[{i}] has {len(demo)} states, fewer than horizon + 1 = {H + 1}, and "
                    "does not end in an absorbing state: give demonstrations of equal length"
                )
            demo = np.concatenate([demo, np.full(H + 1 - len(demo), demo[-1])])
        rows.append(demo)
    return np.stack(rows)


@dataclass
class IRLResult:
    """What `maxent_irl` learned.

    reward (n_states,) = features @ theta; policy (H, n_states, n_actions) the soft-optimal
    time-indexed policy for it; visitation (n_states,) its expected visitation counts over the
    H + 1 steps; demo_visitation the demonstrations' empirical counts; mismatch_history the
    max-norm of the gradient per iteration (the feature-expectation mismatch when l2 = 0).
    """

    reward: np.ndarray
    theta: np.ndarray
    policy: np.ndarray
    visitation: np.ndarray
    demo_visitation: np.ndarray
    iterations: int
    converged: bool
    mismatch_history: list[float] = field(default_factory=list)


def maxent_irl(
    P: np.ndarray,
    demos: Sequence[np.ndarray] | np.ndarray,
    *,
    features: np.ndarray | None = None,
    horizon: int | None = None,
    start_dist: np.ndarray | None = None,
    optimizer: str = "adam",
    lr: float = 0.1,
    tol: float = 1e-3,
    max_iters: int = 5000,
    l2: float = 0.0,
    show_progress: bool = False,
) -> IRLResult:
    """Maximum causal entropy IRL (Ziebart 2010) with a linear reward R = features @ theta.

    The dual objective f(theta) = E_{s_0}[V_0(s_0)] - theta . mu_demo is convex; its gradient is
    the model's expected feature counts minus the demonstrations' (mu = features^T D, D the
    visitation counts over H + 1 steps from `soft_backward_pass` + `expected_visitation`).
    `l2` > 0 adds (l2 / 2) ||theta||^2 (a Gaussian prior): few or noisy demonstrations can have
    visitation counts that no policy under P produces (slip leaks mass into states they never
    visit), and then the unregularised optimum lies at infinity.
    `features`: (n_states, k), default one-hot (k = n_states). `horizon=None`: the longest
    demonstration's length minus one. `start_dist=None`: the demonstrations' first states.
    `optimizer`: "adam" (step size `lr`, from theta = 0) or "lbfgs" (scipy L-BFGS-B on f). Adam is
    the default: L-BFGS needs fewer iterations on small grids, but on large ones it drives the
    rewards of rarely visited states far out before the mismatch test stops it, and the learned
    reward plans worse (benchmarks/bench_irl.py, docs/chapter2.md). Stops when the
    max-norm of the gradient (the feature-expectation mismatch plus l2 * theta; for one-hot
    features and l2 = 0, the visitation mismatch) is <= `tol`, or after `max_iters` iterations.
    """
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    paths = _demo_array(P, demos, horizon)
    H = paths.shape[1] - 1
    one_hot = features is None
    F = np.eye(n_states) if one_hot else np.asarray(features, dtype=float)
    if F.ndim != 2 or F.shape[0] != n_states:
        raise ValueError(f"features must have shape ({n_states}, k), got {F.shape}")
    if start_dist is None:
        start_dist = np.bincount(paths[:, 0], minlength=n_states) / len(paths)
    start_dist = np.asarray(start_dist, dtype=float)
    if start_dist.shape != (n_states,) or not np.isclose(start_dist.sum(), 1.0):
        raise ValueError(f"start_dist must be a distribution of shape ({n_states},)")
    if optimizer not in ("lbfgs", "adam"):
        raise ValueError(f"optimizer must be 'lbfgs' or 'adam', got {optimizer!r}")
    if l2 < 0:
        raise ValueError(f"l2 must be >= 0, got {l2!r}")
    if tol <= 0 or max_iters < 1 or lr <= 0:
        raise ValueError(
            f"tol and lr must be > 0 and max_iters >= 1 (got {tol}, {lr}, {max_iters})"
        )

    successors, probs = _successor_table(P)
    demo_D = np.bincount(paths.ravel(), minlength=n_states) / len(paths)
    mu_demo = demo_D if one_hot else F.T @ demo_D
    history: list[float] = []
    cache: dict = {}

    def evaluate(theta: np.ndarray) -> tuple[float, np.ndarray]:
        reward = theta if one_hot else F @ theta  # skip the identity's n^2 products
        V, policy, D = _soft_passes_compiled(successors, probs, reward, start_dist, H)
        grad = (D if one_hot else F.T @ D) - mu_demo + l2 * theta
        cache.update(theta=theta.copy(), policy=policy, D=D, mismatch=np.abs(grad).max())
        return float(start_dist @ V[0] - theta @ mu_demo + 0.5 * l2 * theta @ theta), grad

    bar = progress(total=max_iters, desc="MaxEnt IRL", disable=not show_progress)

    def record(theta: np.ndarray) -> bool:
        if not np.array_equal(cache.get("theta"), theta):
            evaluate(theta)
        history.append(float(cache["mismatch"]))
        bar.update(1)
        return history[-1] <= tol

    theta = np.zeros(F.shape[1])
    if optimizer == "lbfgs":

        def callback(intermediate_result):
            if record(intermediate_result.x):
                raise StopIteration

        if not record(theta):
            res = minimize(
                evaluate,
                theta,
                jac=True,
                method="L-BFGS-B",
                callback=callback,
                # stop on our own criterion, not on the function-value change
                options={"maxiter": max_iters, "ftol": 0.0, "gtol": tol / 10, "maxcor": 20},
            )
            theta = res.x
    else:
        m, v = np.zeros_like(theta), np.zeros_like(theta)
        beta1, beta2 = 0.9, 0.999
        for k in range(1, max_iters + 1):
            _, grad = evaluate(theta)
            if record(theta):
                break
            m = beta1 * m + (1 - beta1) * grad
            v = beta2 * v + (1 - beta2) * grad**2
            theta = theta - lr * (m / (1 - beta1**k)) / (np.sqrt(v / (1 - beta2**k)) + 1e-8)
    bar.close()
    if not np.array_equal(cache.get("theta"), theta):
        evaluate(theta)
    mismatch = float(cache["mismatch"])
    return IRLResult(
        reward=F @ theta,
        theta=theta,
        policy=cache["policy"].transpose(0, 2, 1),
        visitation=cache["D"],
        demo_visitation=demo_D,
        iterations=len(history) - 1,
        converged=mismatch <= tol,
        mismatch_history=history,
    )


def soft_expert_demos(
    P: np.ndarray,
    reward: np.ndarray,
    n: int,
    horizon: int,
    start: int | np.ndarray,
    rng: int | np.random.Generator | None = None,
) -> np.ndarray:
    """`n` demonstrations (n, horizon + 1) of the soft-optimal (maximum causal entropy) expert
    for `reward`: the time-indexed policy of `soft_backward_pass`, rolled out under `P`."""
    P = check_transitions(P)
    reward = _check_reward(reward, P.shape[1])
    _, policy = soft_backward_pass(P, reward, horizon)
    return sample_trajectories(P, policy, start, horizon, n, rng)


@dataclass
class EVD:
    """Expected value difference from the start distribution, under the true reward.

    evd = v_optimal - v_learned; normalized = evd / (v_optimal - v_uniform), so 0 is as good as
    the true reward's optimal policy and 1 as good as the uniform policy a zero reward gives."""

    evd: float
    normalized: float
    v_optimal: float
    v_learned: float
    v_uniform: float


def greedy_policy(
    P: np.ndarray, reward: np.ndarray, gamma: float, *, rtol: float = 1e-9
) -> np.ndarray:
    """The optimal policy for `reward` as (n_states, n_actions) probabilities, uniform over the
    actions that tie for the best Q (so a constant reward gives the uniform policy)."""
    V, _ = value_iteration(P, reward, gamma)
    Q = q_values(P, reward, V, gamma)
    best = Q >= Q.max(axis=1, keepdims=True) - rtol * max(1.0, np.abs(Q).max())
    return best / best.sum(axis=1, keepdims=True)


def expected_value_difference(
    P: np.ndarray,
    true_reward: np.ndarray,
    learned_reward: np.ndarray,
    *,
    gamma: float,
    start_dist: np.ndarray | int,
) -> EVD:
    """Value under `true_reward` of its optimal policy minus that of the optimal policy for
    `learned_reward` (ties shared uniformly), from `start_dist` (a state or (n_states,))."""
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    true_reward = _check_reward(true_reward, n_states, "true_reward")
    learned_reward = _check_reward(learned_reward, n_states, "learned_reward")
    if np.ndim(start_dist) == 0:
        if not 0 <= int(start_dist) < n_states:
            raise ValueError(f"start_dist must be a state in [0, {n_states}), got {start_dist!r}")
        start_dist = np.eye(n_states)[int(start_dist)]
    start_dist = np.asarray(start_dist, dtype=float)
    if start_dist.shape != (n_states,) or not np.isclose(start_dist.sum(), 1.0):
        raise ValueError(f"start_dist must be a state or a distribution of shape ({n_states},)")
    v_opt = start_dist @ value_iteration(P, true_reward, gamma)[0]
    pi_learned = greedy_policy(P, learned_reward, gamma)
    v_learned = start_dist @ policy_evaluation(P, pi_learned, true_reward, gamma)
    uniform = np.full((n_states, n_actions), 1.0 / n_actions)
    v_uniform = start_dist @ policy_evaluation(P, uniform, true_reward, gamma)
    gap = v_opt - v_uniform
    evd = float(v_opt - v_learned)
    return EVD(
        evd=evd,
        normalized=evd / gap if gap > 0 else 0.0,
        v_optimal=float(v_opt),
        v_learned=float(v_learned),
        v_uniform=float(v_uniform),
    )


# ----- Ng & Russell 2000, section 3: LP IRL with a known policy --------------------------------


def policy_from_demos(P: np.ndarray, demos: Sequence[np.ndarray]) -> np.ndarray:
    """A deterministic expert policy read off demonstrations, shape (n_states,).

    At each visited state (that the demonstrations leave) the action is the one most likely to
    produce the observed next states (a majority vote over the visits); states the
    demonstrations never leave get -1 ("unknown"), which `lp_irl` leaves unconstrained.
    """
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    votes = np.zeros((n_states, n_actions))
    for demo in validate_demos(P, demos):
        s, s_next = demo[:-1], demo[1:]
        # the action under which this transition is likeliest
        a = np.argmax(P[:, s, s_next], axis=0)
        np.add.at(votes, (s, a), 1.0)
    policy = votes.argmax(axis=1)
    policy[votes.sum(axis=1) == 0] = -1
    return policy


def _check_policy(policy: np.ndarray, n_states: int, n_actions: int) -> np.ndarray:
    policy = np.asarray(policy)
    if policy.shape != (n_states,) or not np.issubdtype(policy.dtype, np.integer):
        raise ValueError(f"policy must be an integer array of shape ({n_states},)")
    if policy.min() < -1 or policy.max() >= n_actions or policy.max() < 0:
        raise ValueError(f"policy entries must lie in [0, {n_actions}) (or -1 for unknown)")
    return policy


def _expert_P(P: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """P_pi (n_states, n_states): the expert's rows; unknown states (-1) act uniformly."""
    n_actions, n_states, _ = P.shape
    pi = np.full((n_states, n_actions), 1.0 / n_actions)
    known = policy >= 0
    pi[known] = np.eye(n_actions)[policy[known]]
    return np.einsum("sa,ast->st", pi, P)


def theorem3_margins(
    P: np.ndarray, policy: np.ndarray, reward: np.ndarray, gamma: float
) -> np.ndarray:
    """(P_pi(s) - P_a(s)) (I - gamma P_pi)^-1 R for every state and action, (n_states, n_actions).

    Ng & Russell's Theorem 3: the policy is optimal for R iff every entry is >= 0 (the expert's
    own action has margin 0). Unknown states (-1) get NaN."""
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    policy = _check_policy(policy, n_states, n_actions)
    reward = _check_reward(reward, n_states)
    gamma = _check_gamma(gamma)
    P_pi = _expert_P(P, policy)
    V = np.linalg.solve(np.eye(n_states) - gamma * P_pi, reward)
    margins = (P_pi @ V)[:, None] - np.einsum("ast,t->sa", P, V)
    margins[policy < 0] = np.nan
    return margins


def certifies_optimal(
    P: np.ndarray, policy: np.ndarray, reward: np.ndarray, gamma: float, *, atol: float = 1e-8
) -> bool:
    """True if `reward` makes `policy` optimal at its known states by Theorem 3.

    The condition is non-strict, so a constant (e.g. zero) reward certifies every policy; that
    the LP's reward is informative shows in its positive total margin, not in this check."""
    margins = theorem3_margins(P, policy, reward, gamma)
    return bool(np.nanmin(margins) >= -atol)


def lp_irl(
    P: np.ndarray, policy: np.ndarray, *, gamma: float, l1: float, r_max: float = 1.0
) -> np.ndarray:
    """Ng & Russell (2000) section 3: the reward that makes `policy` optimal with the largest
    total margin, less an L1 penalty:

        maximize  sum_s min_{a != pi(s)} (P_pi(s) - P_a(s)) V  -  l1 * ||R||_1
        s.t.      (P_pi(s) - P_a(s)) V >= 0 for all a != pi(s),  |R_s| <= r_max,
                  V = (I - gamma P_pi)^-1 R.

    V enters as a variable tied to R by the sparse equality (I - gamma P_pi) V = R, so no
    dense inverse is formed and every constraint row has a handful of entries; HiGHS solves it.
    `policy` (n_states,) holds the expert's action, or -1 where it is unknown (no constraint and
    no objective term there; the expert is taken to act uniformly there). Returns R (n_states,).
    """
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    policy = _check_policy(policy, n_states, n_actions)
    gamma = _check_gamma(gamma)
    if l1 < 0:
        raise ValueError(f"l1 must be >= 0, got {l1!r}")
    if r_max <= 0:
        raise ValueError(f"r_max must be > 0, got {r_max!r}")
    n = n_states
    P_pi = sp.csr_matrix(_expert_P(P, policy))
    known = np.flatnonzero(policy >= 0)
    # one block per action: rows (s, a) with a != pi(s), giving (P_pi(s) - P_a(s))
    diff_rows, t_rows = [], []
    for a in range(n_actions):
        rows = known[policy[known] != a]
        diff_rows.append((P_pi[rows] - sp.csr_matrix(P[a][rows])).tocsr())
        t_rows.append(
            sp.csr_matrix((np.ones(len(rows)), (np.arange(len(rows)), rows)), (len(rows), n))
        )
    D = sp.vstack(diff_rows)
    T = sp.vstack(t_rows)
    eye = sp.identity(n, format="csr")

    def Z(k: int) -> sp.csr_matrix:  # an all-zero block of k rows
        return sp.csr_matrix((k, n))

    m = D.shape[0]
    # variables x = [R, V, t, u]: t_s is the smallest margin at s, u_s bounds |R_s|. The bound
    # t_s >= 0 together with t_s <= every margin at s is the constraint "margins >= 0", so those
    # rows need not be written twice.
    A_ub = sp.vstack(
        [
            sp.hstack([Z(m), -D, T, Z(m)]),  # t_s <= (P_pi(s) - P_a(s)) V
            sp.hstack([eye, Z(n), Z(n), -eye]),  # R <= u
            sp.hstack([-eye, Z(n), Z(n), -eye]),  # -R <= u
        ]
    ).tocsc()
    b_ub = np.zeros(A_ub.shape[0])
    A_eq = sp.hstack([-eye, eye - gamma * P_pi, Z(n), Z(n)]).tocsc()  # (I - gamma P_pi) V = R
    b_eq = np.zeros(n)
    has_t = np.zeros(n, dtype=bool)
    has_t[known] = True
    c = np.concatenate([np.zeros(2 * n), -has_t.astype(float), np.full(n, l1)])
    bounds = (
        [(-r_max, r_max)] * n
        + [(None, None)] * n
        + [(0.0, None) if k else (0.0, 0.0) for k in has_t]
        + [(0.0, r_max)] * n
    )
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status != 0:
        raise RuntimeError(f"LP IRL: linprog failed: {res.message}")
    return res.x[:n]


# ----- Ng & Russell 2000, section 5: LP IRL from sampled trajectories --------------------------


def discounted_feature_sums(paths: np.ndarray, features: np.ndarray, gamma: float) -> np.ndarray:
    """Monte Carlo estimate of each basis function's value, mean_i sum_t gamma^t phi(s_t^i),
    from trajectories (m, T + 1). Returns (k,)."""
    discounts = gamma ** np.arange(paths.shape[1])
    return np.einsum("t,mtk->k", discounts, features[paths]) / len(paths)


@dataclass
class SampledLPResult:
    """What `lp_irl_sampled` found: reward (n_states,) = features @ alpha, the weights alpha
    (k,), the candidate policies (n_rounds + 1, n_states; the first, all -1, stands for the
    uniform random policy the search starts from), the Monte Carlo feature values of each
    (n_rounds + 1, k) and the LP objective per round."""

    reward: np.ndarray
    alpha: np.ndarray
    policies: np.ndarray
    policy_values: np.ndarray
    objective: list[float]


def lp_irl_sampled(
    P: np.ndarray,
    demos: Sequence[np.ndarray] | np.ndarray,
    *,
    gamma: float,
    features: np.ndarray | None = None,
    n_rounds: int = 10,
    n_rollouts: int = 100,
    rng: int | np.random.Generator | None = None,
) -> SampledLPResult:
    """Ng & Russell (2000) section 5: LP IRL from sampled trajectories, R = features @ alpha.

    V_hat^pi(s_0) = alpha . v_pi with v_pi the Monte Carlo discounted feature sums of `n_rollouts`
    rollouts of pi (of the demonstrations for the expert). Starting from a uniformly random
    policy, each round solves

        maximize  sum_i p(alpha . (v_expert - v_pi_i))   s.t. |alpha_j| <= 1,
        p(x) = x for x >= 0 and 2x otherwise,

    then adds the policy optimal for the new reward. p is concave, so p(x) = min(x, 2x) is an LP
    with one auxiliary variable per candidate policy.
    """
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    gamma = _check_gamma(gamma)
    paths = _demo_array(P, demos, None)
    F = np.eye(n_states) if features is None else np.asarray(features, dtype=float)
    if F.ndim != 2 or F.shape[0] != n_states:
        raise ValueError(f"features must have shape ({n_states}, k), got {F.shape}")
    if n_rounds < 1 or n_rollouts < 1:
        raise ValueError(f"n_rounds and n_rollouts must be >= 1, got {n_rounds}, {n_rollouts}")
    rng = make_rng(rng)
    k = F.shape[1]
    H = paths.shape[1] - 1
    start_dist = np.bincount(paths[:, 0], minlength=n_states) / len(paths)
    v_expert = discounted_feature_sums(paths, F, gamma)

    def rollout_values(pi: np.ndarray) -> np.ndarray:
        return discounted_feature_sums(
            sample_trajectories(P, pi, start_dist, H, n_rollouts, rng), F, gamma
        )

    policies = [np.full(n_states, -1)]  # -1: the first candidate is the uniform random policy
    values = [rollout_values(np.full((n_states, n_actions), 1.0 / n_actions))]
    objective: list[float] = []
    alpha = np.zeros(k)
    for _ in range(n_rounds):
        diffs = v_expert - np.array(values)  # (i, k)
        n_pi = len(diffs)
        # variables [alpha (k), z (n_pi)]: maximize sum z, z_i <= x_i and z_i <= 2 x_i
        A_ub = np.block([[-diffs, np.eye(n_pi)], [-2 * diffs, np.eye(n_pi)]])
        c = np.concatenate([np.zeros(k), -np.ones(n_pi)])
        bounds = [(-1.0, 1.0)] * k + [(None, None)] * n_pi
        res = linprog(c, A_ub=A_ub, b_ub=np.zeros(2 * n_pi), bounds=bounds, method="highs")
        if res.status != 0:
            raise RuntimeError(f"sampled LP IRL: linprog failed: {res.message}")
        alpha = res.x[:k]
        objective.append(float(-res.fun))
        _, pi = value_iteration(P, F @ alpha, gamma)
        policies.append(pi)
        values.append(rollout_values(pi))
    return SampledLPResult(
        reward=F @ alpha,
        alpha=alpha,
        policies=np.array(policies),
        policy_values=np.array(values),
        objective=objective,
    )
