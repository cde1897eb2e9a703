"""An N x N grid-world MDP (transition tensor), its Gymnasium environment, expert demonstrations.

Conventions used throughout the chapter:
- states `s = row * size + col`, row 0 at the top, column 0 at the left;
- actions 0 up, 1 down, 2 left, 3 right (the book's order);
- `P[a, s, s_next]`: (n_actions, n_states, n_states) transition probabilities;
- a demonstration is a 1-D integer array of the states visited, in order.

With probability `slip` a move goes in a uniformly random one of the four directions instead of
the intended one (Ng & Russell 2000's 30%-noise grid), so the intended direction gets
`1 - slip + slip / 4`. A move off the grid leaves the agent where it is.

Importing this module registers the environment as `rlpractice/GridWorld-v0`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

from rlpractice.repro import make_rng

ACTIONS: tuple[str, ...] = ("up", "down", "left", "right")
# (d_row, d_col) of each action; row 0 is the top, so "up" decreases the row.
MOVES: np.ndarray = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)])
ENV_ID = "rlpractice/GridWorld-v0"


class GridWorld:
    """The tabular MDP: `size` x `size` cells, four actions, optional slip and absorbing goal.

    `start` is the start state (an int) and `goal` the goal state (default: the bottom-right
    corner, `size * size - 1`). With `absorbing_goal=True` every action at the goal stays there.
    `P` is the dense (n_actions, n_states, n_states) tensor; `P_sparse[a]` the same as CSR
    matrices (n_states, n_states).
    """

    def __init__(
        self,
        size: int,
        *,
        slip: float = 0.0,
        start: int = 0,
        goal: int | None = None,
        absorbing_goal: bool = True,
    ) -> None:
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
            raise ValueError(f"size must be an integer >= 2, got {size!r}")
        if not 0.0 <= float(slip) <= 1.0:
            raise ValueError(f"slip must lie in [0, 1], got {slip!r}")
        self.size = int(size)
        self.n_states = self.size * self.size
        self.n_actions = len(ACTIONS)
        self.slip = float(slip)
        self.start = self._check_state(start, "start")
        self.goal = self.n_states - 1 if goal is None else self._check_state(goal, "goal")
        self.absorbing_goal = bool(absorbing_goal)
        self.P = transition_tensor(self.size, self.slip, self.goal if absorbing_goal else None)
        self.P_sparse = [sp.csr_matrix(self.P[a]) for a in range(self.n_actions)]

    def _check_state(self, s: int, name: str) -> int:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
            raise ValueError(f"{name} must be an integer state, got {s!r}")
        if not 0 <= s < self.n_states:
            raise ValueError(f"{name} must lie in [0, {self.n_states}), got {s}")
        return int(s)

    def to_state(self, row: int, col: int) -> int:
        """The state index of cell (row, col)."""
        if not (0 <= row < self.size and 0 <= col < self.size):
            raise ValueError(f"(row, col) = ({row}, {col}) lies outside a {self.size} grid")
        return int(row * self.size + col)

    def to_coords(self, s: int) -> tuple[int, int]:
        """The (row, col) of state `s`."""
        s = self._check_state(s, "s")
        return divmod(s, self.size)

    def goal_reward(self, value: float = 1.0) -> np.ndarray:
        """The reward that is `value` at the goal and 0 elsewhere, shape (n_states,)."""
        reward = np.zeros(self.n_states)
        reward[self.goal] = value
        return reward

    def __repr__(self) -> str:
        return (
            f"GridWorld(size={self.size}, slip={self.slip}, start={self.start}, "
            f"goal={self.goal}, absorbing_goal={self.absorbing_goal})"
        )


def transition_tensor(size: int, slip: float, absorbing: int | None = None) -> np.ndarray:
    """P[a, s, s_next] of the grid: the intended move with probability 1 - slip, else a
    uniformly random one of the four moves (which may be the intended one). Moves off the grid
    stay put; an `absorbing` state keeps every action where it is. Shape (4, n, n), n = size**2.
    """
    n = size * size
    rows, cols = np.divmod(np.arange(n), size)
    # deterministic[d, s]: where move d takes state s
    deterministic = np.empty((len(MOVES), n), dtype=int)
    for d, (dr, dc) in enumerate(MOVES):
        r = np.clip(rows + dr, 0, size - 1)
        c = np.clip(cols + dc, 0, size - 1)
        deterministic[d] = r * size + c
    P = np.zeros((len(MOVES), n, n))
    states = np.arange(n)
    for a in range(len(MOVES)):
        np.add.at(P[a], (states, deterministic[a]), 1.0 - slip)
        for d in range(len(MOVES)):
            np.add.at(P[a], (states, deterministic[d]), slip / len(MOVES))
    if absorbing is not None:
        P[:, absorbing, :] = 0.0
        P[:, absorbing, absorbing] = 1.0
    return P


def check_transitions(P: np.ndarray) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    if P.ndim != 3 or P.shape[1] != P.shape[2]:
        raise ValueError(f"P must have shape (n_actions, n_states, n_states), got {P.shape}")
    if np.any(P < 0) or not np.allclose(P.sum(axis=2), 1.0, atol=1e-8):
        raise ValueError("P must hold probabilities: P[a, s, :] must be >= 0 and sum to 1")
    return P


def validate_demos(P: np.ndarray, demos: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Check and return the demonstrations as integer arrays.

    Every state index must lie in range and each consecutive pair (s, s_next) must be reachable
    in one step under some action (`P[a, s, s_next] > 0`); otherwise a ValueError says which
    demonstration and step is wrong.
    """
    P = check_transitions(P)
    n_states = P.shape[1]
    if isinstance(demos, np.ndarray) and demos.ndim == 1:
        raise ValueError("demos must be a list of 1-D state arrays (or a 2-D array), got 1-D")
    if len(demos) == 0:
        raise ValueError("demos must hold at least one demonstration")
    reachable = P.max(axis=0) > 0
    checked = []
    for i, demo in enumerate(demos):
        demo = np.asarray(demo)
        if demo.ndim != 1 or len(demo) == 0 or not np.issubdtype(demo.dtype, np.integer):
            raise ValueError(f"demos[{i}] must be a non-empty 1-D integer array of states")
        if demo.min() < 0 or demo.max() >= n_states:
            raise ValueError(f"demos[{i}] holds a state outside [0, {n_states})")
        ok = reachable[demo[:-1], demo[1:]]
        if not ok.all():
            t = int(np.argmin(ok))
            raise ValueError(
                f"demos[{i}] steps from state {demo[t]} to {demo[t + 1]} at t={t}, "
                "which no action can reach"
            )
        checked.append(demo.astype(np.int64))
    return checked


def shortest_path_policy(world: GridWorld) -> np.ndarray:
    """A deterministic expert, shape (n_states,): at each state the first action (in the book's
    order) whose intended move shortens the grid distance to the goal; at the goal, action 0.
    """
    dist = _distances_to_goal(world)
    policy = np.zeros(world.n_states, dtype=np.int64)
    for s in range(world.n_states):
        if s != world.goal:
            nxt = [_move(world, s, a) for a in range(world.n_actions)]
            policy[s] = int(np.argmin([dist[t] for t in nxt]))
    return policy


def _move(world: GridWorld, s: int, a: int) -> int:
    r, c = divmod(s, world.size)
    r = min(max(r + MOVES[a, 0], 0), world.size - 1)
    c = min(max(c + MOVES[a, 1], 0), world.size - 1)
    return int(r * world.size + c)


def _distances_to_goal(world: GridWorld) -> np.ndarray:
    dist = np.full(world.n_states, np.inf)
    dist[world.goal] = 0
    queue = deque([world.goal])
    while queue:
        s = queue.popleft()
        for a in range(world.n_actions):
            t = _move(world, s, a)  # moves are symmetric, so neighbours of s reach s in one step
            if dist[t] == np.inf:
                dist[t] = dist[s] + 1
                queue.append(t)
    return dist


def sample_trajectories(
    P: np.ndarray,
    policy: np.ndarray,
    start: int | np.ndarray,
    horizon: int,
    n: int,
    rng: int | np.random.Generator | None = None,
) -> np.ndarray:
    """Roll out `n` trajectories of `horizon` steps (horizon + 1 states each) under `P`.

    `policy` is deterministic (n_states,), stationary stochastic (n_states, n_actions) or
    time-indexed (horizon, n_states, n_actions). `start` is a state or a start distribution
    (n_states,). Returns an int array (n, horizon + 1).
    """
    P = check_transitions(P)
    n_actions, n_states, _ = P.shape
    rng = make_rng(rng)
    policy = np.asarray(policy)
    if horizon < 0 or n < 1:
        raise ValueError(f"horizon must be >= 0 and n >= 1, got horizon={horizon}, n={n}")
    if policy.shape == (n_states,):
        # -1 would silently index the last action
        if not np.issubdtype(policy.dtype, np.integer) or not (
            0 <= policy.min() and policy.max() < n_actions
        ):
            raise ValueError(f"policy must hold actions in [0, {n_actions}), got {policy!r}")
        policy = np.eye(n_actions)[policy]
    if policy.shape == (n_states, n_actions):
        policy = np.broadcast_to(policy, (max(horizon, 1), n_states, n_actions))
    if policy.shape != (max(horizon, 1), n_states, n_actions) and horizon > 0:
        raise ValueError(f"policy has shape {policy.shape}, which does not fit P {P.shape}")
    states = np.empty((n, horizon + 1), dtype=np.int64)
    if np.ndim(start) == 0:
        if not 0 <= int(start) < n_states:
            raise ValueError(f"start must lie in [0, {n_states}), got {start!r}")
        states[:, 0] = int(start)
    else:
        states[:, 0] = rng.choice(n_states, size=n, p=np.asarray(start, dtype=float))
    cum_P = np.cumsum(P, axis=2)
    for t in range(horizon):
        s = states[:, t]
        cum_pi = np.cumsum(policy[t][s], axis=1)
        a = np.minimum((rng.random((n, 1)) > cum_pi).sum(axis=1), n_actions - 1)
        states[:, t + 1] = np.minimum((rng.random((n, 1)) > cum_P[a, s]).sum(axis=1), n_states - 1)
    return states


def noisy_expert_demos(
    world: GridWorld,
    n: int,
    *,
    noise_prob: float = 0.1,
    max_steps: int | None = None,
    rng: int | np.random.Generator | None = None,
) -> list[np.ndarray]:
    """The book's noisy expert: the shortest-path action, except with probability `noise_prob`
    a uniformly random action; the world's own slip then applies. Each demonstration runs from
    `world.start` until it reaches the goal or `max_steps` (default 4 * size) moves.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n!r}")
    if not 0.0 <= noise_prob <= 1.0:
        raise ValueError(f"noise_prob must lie in [0, 1], got {noise_prob!r}")
    max_steps = 4 * world.size if max_steps is None else max_steps
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    rng = make_rng(rng)
    pi = np.eye(world.n_actions)[shortest_path_policy(world)]
    pi = (1.0 - noise_prob) * pi + noise_prob / world.n_actions
    demos = []
    for _ in range(n):
        states = [world.start]
        while states[-1] != world.goal and len(states) <= max_steps:
            s = states[-1]
            a = rng.choice(world.n_actions, p=pi[s])
            states.append(int(rng.choice(world.n_states, p=world.P[a, s])))
        demos.append(np.array(states, dtype=np.int64))
    return demos


def book_demos(which: int) -> list[np.ndarray]:
    """The chapter's two fixed demonstration sets on the 5 x 5 grid, all ending at state 24.

    Set 1: six experts that agree wherever their paths meet (one deterministic policy): four
    start at 0 and go down the left edge, then along the bottom row; two start at 1 and 2 and go
    down their columns first (experts that agree everywhere need different starts to differ).
    Set 2: eleven experts from state 0 that take several different, equally short (eight-move)
    routes, so at some states they disagree.
    """
    if which == 1:
        routes = [
            [0, 5, 10, 15, 20, 21, 22, 23, 24],
            [0, 5, 10, 15, 20, 21, 22, 23, 24],
            [0, 5, 10, 15, 20, 21, 22, 23, 24],
            [0, 5, 10, 15, 20, 21, 22, 23, 24],
            [1, 6, 11, 16, 21, 22, 23, 24],
            [2, 7, 12, 17, 22, 23, 24],
        ]
    elif which == 2:
        routes = [
            [0, 5, 10, 15, 20, 21, 22, 23, 24],
            [0, 5, 10, 15, 20, 21, 22, 23, 24],
            [0, 5, 10, 15, 16, 21, 22, 23, 24],
            [0, 5, 10, 11, 16, 21, 22, 23, 24],
            [0, 5, 10, 11, 12, 17, 22, 23, 24],
            [0, 1, 6, 11, 16, 21, 22, 23, 24],
            [0, 1, 6, 11, 12, 13, 18, 23, 24],
            [0, 1, 2, 7, 12, 17, 22, 23, 24],
            [0, 1, 2, 3, 4, 9, 14, 19, 24],
            [0, 1, 2, 3, 8, 13, 18, 19, 24],
            [0, 5, 6, 7, 8, 13, 14, 19, 24],
        ]
    else:
        raise ValueError(f"which must be 1 or 2, got {which!r}")
    return [np.array(r, dtype=np.int64) for r in routes]


class GridWorldEnv(gym.Env):
    """Gymnasium view of `GridWorld`: observation = state index, action in {0 up, 1 down,
    2 left, 3 right}. The reward on a step is `reward[s_next]` (default 1 at the goal); the
    episode terminates on reaching an absorbing goal (truncation is left to the TimeLimit that
    the registered id adds).

    The planners in `rlpractice.irl` instead credit R(s_t) for the state occupied at every step,
    with the absorbing goal paying R(goal) forever. Until an absorbing state is reached their
    return is R(s_0) + gamma * (this env's return), so both rank policies alike; at the goal the
    env pays its reward once and stops. For a reward that is positive at the goal and zero
    elsewhere (the default, and every true reward in the chapter) both give the same optimal
    policy (reach the goal as early as possible); for other rewards they may not, and the
    chapter's results all come from the planners, not from this env.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        size: int = 5,
        *,
        slip: float = 0.0,
        start: int = 0,
        goal: int | None = None,
        absorbing_goal: bool = True,
        reward: np.ndarray | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.world = GridWorld(
            size, slip=slip, start=start, goal=goal, absorbing_goal=absorbing_goal
        )
        reward = self.world.goal_reward() if reward is None else np.asarray(reward, dtype=float)
        if reward.shape != (self.world.n_states,):
            raise ValueError(f"reward must have shape ({self.world.n_states},), got {reward.shape}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.reward = reward
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Discrete(self.world.n_states)
        self.action_space = gym.spaces.Discrete(self.world.n_actions)
        self._cum_P = np.cumsum(self.world.P, axis=2)
        self._state = self.world.start

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._state = self.world.start
        return np.int64(self._state), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be one of 0..3, got {action!r}")
        u = self.np_random.random()
        s_next = int(np.searchsorted(self._cum_P[int(action), self._state], u, side="right"))
        self._state = min(s_next, self.world.n_states - 1)
        terminated = self.world.absorbing_goal and self._state == self.world.goal
        return np.int64(self._state), float(self.reward[self._state]), terminated, False, {}

    def render(self):
        if self.render_mode != "ansi":
            return None
        cells = np.full(self.world.n_states, ".")
        cells[self.world.goal] = "G"
        cells[self._state] = "A"
        return "\n".join(" ".join(row) for row in cells.reshape(self.world.size, -1)) + "\n"


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point=GridWorldEnv, max_episode_steps=200)
