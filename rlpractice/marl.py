"""Minimax-Q and independent Q-learning in Littman's soccer, with Littman's tests and exact ones.

Minimax-Q follows Figure 1 of Littman (1994): Q(s, a, o) = 1 and V(s) = 1 for every state,
pi(s) uniform, alpha = 1; with probability `explore` the learner acts uniformly at random, else
it samples pi(s); after each step

    Q(s, a, o) <- (1 - alpha) Q(s, a, o) + alpha (r + gamma V(s'))
    pi(s)      <- argmax_pi min_o sum_a pi(a) Q(s, a, o)       (a linear program)
    V(s)       <- min_o sum_a pi(s, a) Q(s, a, o)
    alpha      <- alpha * decay

The paper leaves two details open; here (i) a goal ends the update: the target is just r, with
no bootstrap from the reset board; (ii) a draw resets the board, but the update bootstraps from
the real next state s', because a draw is the experimenter's way of cutting games short, not an
event of the game. Independent Q-learning is the same loop with `max_a Q(s, a)` in place of the
matrix game and no opponent action in its table.

Every player exposes `policy_table()`: an (800, 5) array of action probabilities in the state
index of `rlpractice.soccer`, actions in absolute directions (N, S, E, W, stand) for either side.

Win rates ("% won") count goal-ended games only, wins / (wins + losses): with draws counted a
player could not win 99% of its games against a random opponent at draw probability 0.1, which
the paper reports. Exact evaluations use the draw probability as the per-step chance that a game
ends undecided, which makes the challenger's discounted return with gamma = 1 - draw_prob equal
to its P(win) - P(loss).
"""

# ruff: noqa: NPY002 (numba's compiled code supports only the legacy np.random API)
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from rlpractice import soccer
from rlpractice.games import _certify, _solve, _solve_into
from rlpractice.repro import make_rng

N_STATES, N_ACTIONS = soccer.N_STATES, soccer.N_ACTIONS
# alpha decay per step of the paper: 0.01 ** (1 / 10**6), so alpha reaches 0.01 after 10^6 steps
LITTMAN_DECAY = 0.9999954
_FIXED, _MINIMAX_Q, _Q_LEARNING = 0, 1, 2
SIDES = ("A", "B")


def decay_for(steps: int, final_alpha: float = 0.01) -> float:
    """Per-step alpha decay that reaches `final_alpha` after `steps` steps (the paper's schedule,
    rescaled; 10^6 steps give 0.9999954)."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if not 0.0 < final_alpha <= 1.0:
        raise ValueError(f"final_alpha must be in (0, 1], got {final_alpha}")
    return float(final_alpha ** (1.0 / steps))


def check_policy(policy, name: str = "policy") -> np.ndarray:
    """Validate a policy table: shape (800, 5), non-negative, rows summing to 1."""
    policy = np.asarray(policy, dtype=np.float64)
    if policy.shape != (N_STATES, N_ACTIONS):
        raise ValueError(f"{name} must have shape (800, 5), got {policy.shape}")
    if not np.all(np.isfinite(policy)) or policy.min() < 0:
        raise ValueError(f"{name} must hold non-negative probabilities")
    if not np.allclose(policy.sum(axis=1), 1.0, atol=1e-8):
        worst = int(np.argmax(np.abs(policy.sum(axis=1) - 1.0)))
        raise ValueError(
            f"{name}: every row must sum to 1 (row {worst} sums to {policy[worst].sum():.6g})"
        )
    return np.ascontiguousarray(policy)


def _check_gamma(gamma: float) -> float:
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be in [0, 1) for value iteration to converge, got {gamma}")
    return float(gamma)


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side must be 'A' or 'B', got {side!r}")
    return side


def _as_policy(player_or_policy, name: str) -> np.ndarray:
    if isinstance(player_or_policy, Player):
        return check_policy(player_or_policy.policy_table(), name)
    return check_policy(player_or_policy, name)


class Player:
    """A soccer player: `policy_table()` -> (800, 5) action probabilities, never learning."""

    kind = _FIXED

    def policy_table(self) -> np.ndarray:
        raise NotImplementedError


class RandomPlayer(Player):
    """Uniformly random over the five actions in every state."""

    def policy_table(self) -> np.ndarray:
        return np.full((N_STATES, N_ACTIONS), 1.0 / N_ACTIONS)


class FixedPlayer(Player):
    """Plays a given (800, 5) policy table (a frozen learner, a best response, ...)."""

    def __init__(self, policy):
        self.policy = check_policy(policy, "policy").copy()

    def policy_table(self) -> np.ndarray:
        return self.policy.copy()


class HandBuiltPlayer(Player):
    """A deterministic player for `side` "A" or "B", with these rules.

    With the ball: at its goal column in a goal row, shoot (step into the goal); at its goal
    column outside the goal rows, step toward them; otherwise step toward the goal unless the
    opponent stands right in front, in which case sidestep toward the goal rows (row 1 goes S,
    row 2 goes N, rows 0/3 go toward the middle). Without the ball: block, i.e. walk to the
    square just in front of the carrier (on its way to its goal; at the goal column, the
    goal-mouth square it must enter, or the carrier itself when it stands in the mouth),
    columns first, and stand once there.
    Walking into the carrier is a harmless bump, since only the carrier can lose the ball.
    """

    def __init__(self, side: str = "A"):
        self.side = _check_side(side)

    def policy_table(self) -> np.ndarray:
        table = np.zeros((N_STATES, N_ACTIONS))
        for s in range(N_STATES):
            table[s, self._action(s) if soccer.VALID[s] else soccer.STAND] = 1.0
        return table

    def _action(self, s: int) -> int:
        cell_a, cell_b, ball = soccer.decode(s)
        me, other = (0, 1) if self.side == "A" else (1, 0)
        row, col = divmod((cell_a, cell_b)[me], soccer.N_COLS)
        o_row, o_col = divmod((cell_a, cell_b)[other], soccer.N_COLS)
        if ball == me:
            forward, goal_col = (soccer.WEST, 0) if me == 0 else (soccer.EAST, soccer.N_COLS - 1)
            to_middle = soccer.SOUTH if row in (0, 1) else soccer.NORTH
            if col == goal_col:
                return forward if row in soccer.GOAL_ROWS else to_middle
            ahead = (row, col - 1) if me == 0 else (row, col + 1)
            return to_middle if ahead == (o_row, o_col) else forward
        # the carrier is the opponent: stand in its way
        step = -1 if other == 0 else 1
        t_row, t_col = o_row, min(max(o_col + step, 0), soccer.N_COLS - 1)
        if (t_row, t_col) == (o_row, o_col):
            t_row = min(max(o_row, 1), 2) if o_row in (0, 3) else o_row
        if col != t_col:
            return soccer.EAST if t_col > col else soccer.WEST
        if row != t_row:
            return soccer.SOUTH if t_row > row else soccer.NORTH
        return soccer.STAND


class _Learner(Player):
    n_opp: int  # opponent actions kept in Q: 5 for minimax-Q, 1 (ignored) for Q-learning

    def __init__(
        self,
        *,
        gamma: float = 0.9,
        alpha: float = 1.0,
        decay: float = LITTMAN_DECAY,
        explore: float = 0.2,
    ):
        for name, value in (
            ("gamma", gamma),
            ("alpha", alpha),
            ("decay", decay),
            ("explore", explore),
        ):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        self.gamma, self.alpha, self.decay, self.explore = gamma, alpha, decay, explore
        self.Q = np.ones((N_STATES, N_ACTIONS, self.n_opp))
        self.V = np.ones(N_STATES)
        self.pi = np.full((N_STATES, N_ACTIONS), 1.0 / N_ACTIONS)
        self.steps_trained = 0

    def policy_table(self) -> np.ndarray:
        return self.pi.copy()


class MinimaxQPlayer(_Learner):
    """Littman's minimax-Q: Q (800, 5, 5) indexed [s, own action, opponent action], V (800,),
    pi (800, 5); defaults are the paper's (gamma 0.9, alpha 1 decayed by 0.9999954, explore 0.2).
    """

    kind = _MINIMAX_Q
    n_opp = N_ACTIONS


class QLearningPlayer(_Learner):
    """Independent Q-learning: Q (800, 5, 1), the opponent's action ignored; pi is greedy
    (uniform over tied maxima). Same defaults as `MinimaxQPlayer`."""

    kind = _Q_LEARNING
    n_opp = 1


@njit(cache=True)
def _act(p, explore):
    if explore > 0.0 and np.random.random() < explore:
        return np.random.randint(N_ACTIONS)
    u = np.random.random()
    total = 0.0
    for a in range(N_ACTIONS - 1):
        total += p[a]
        if u < total:
            return a
    return N_ACTIONS - 1


@njit(cache=True)
def _learn(kind, Q, V, pi, q, s, a, o, r, s_next, alpha, gamma, T, basis):
    """One update of a learner of `kind`; returns 1 if the LP fell back to kernel enumeration.

    q (800, 5) keeps the opponent's minimax strategy of each state's last solved game: when the
    old pair (pi(s), q(s)) still certifies the updated game (zero duality gap), it is still
    optimal and the simplex is skipped. T, basis: the solver's workspace.
    """
    target = r if s_next < 0 else r + gamma * V[s_next]  # no bootstrap past a goal
    if kind == _MINIMAX_Q:
        Q[s, a, o] = (1.0 - alpha) * Q[s, a, o] + alpha * target
        still_optimal, v, _ = _certify(Q[s], pi[s], q[s])
        method = 0
        if not still_optimal:
            v, _, method = _solve_into(Q[s], T, basis, pi[s], q[s])
        V[s] = v
        return method
    Q[s, a, 0] = (1.0 - alpha) * Q[s, a, 0] + alpha * target
    best = Q[s, 0, 0]
    for b in range(1, N_ACTIONS):
        best = max(best, Q[s, b, 0])
    n_best = 0
    for b in range(N_ACTIONS):
        if Q[s, b, 0] == best:
            n_best += 1
    for b in range(N_ACTIONS):
        pi[s, b] = 1.0 / n_best if Q[s, b, 0] == best else 0.0
    V[s] = best
    return 0


@njit(cache=True)
def _run(
    next_state, reward_a, starts, kinds, Q_a, V_a, pi_a, Q_b, V_b, pi_b, params, steps, seed, counts
):
    """The game loop for every use (training, Littman's test): `steps` steps from a fresh board.

    kinds (2,): 0 fixed, 1 minimax-Q, 2 Q-learning for A and B. params (9,): alpha_a, alpha_b,
    decay_a, decay_b, explore_a, explore_b, gamma_a, gamma_b, draw_prob. counts (4,) int64 is
    incremented: goals by A, goals by B, draws, LP fallbacks. Returns the final (alpha_a, alpha_b).
    Numba's generator, seeded here, is private to compiled code (not NumPy's global one).
    """
    np.random.seed(seed)
    alpha_a, alpha_b = params[0], params[1]
    T = np.empty((N_ACTIONS + 1, 2 * N_ACTIONS + 1))
    basis = np.empty(N_ACTIONS, dtype=np.int64)
    q_a = np.full((N_STATES, N_ACTIONS), 1.0 / N_ACTIONS)
    q_b = np.full((N_STATES, N_ACTIONS), 1.0 / N_ACTIONS)
    s = starts[np.random.randint(2)]
    for _ in range(steps):
        a = _act(pi_a[s], params[4])
        b = _act(pi_b[s], params[5])
        order = 0 if np.random.random() < 0.5 else 1
        s_next = next_state[s, a, b, order]
        r = reward_a[s, a, b, order]
        if kinds[0] != _FIXED:
            counts[3] += _learn(
                kinds[0], Q_a, V_a, pi_a, q_a, s, a, b, r, s_next, alpha_a, params[6], T, basis
            )
            alpha_a *= params[2]
        if kinds[1] != _FIXED:
            counts[3] += _learn(
                kinds[1], Q_b, V_b, pi_b, q_b, s, b, a, -r, s_next, alpha_b, params[7], T, basis
            )
            alpha_b *= params[3]
        if s_next < 0:
            counts[0 if r > 0 else 1] += 1
            s = starts[np.random.randint(2)]
        elif np.random.random() < params[8]:
            counts[2] += 1  # a draw: reset, though the update above used the real s_next
            s = starts[np.random.randint(2)]
        else:
            s = s_next
    return alpha_a, alpha_b


@dataclass(frozen=True)
class TrainStats:
    """What happened during `train`: steps, goals by A and B, draws, LP fallbacks."""

    steps: int
    goals_a: int
    goals_b: int
    draws: int
    lp_fallbacks: int


def _check_steps(steps: int, name: str = "steps") -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {steps!r}")
    return int(steps)


def _side_arrays(player: Player, name: str):
    if not isinstance(player, Player):
        raise ValueError(
            f"{name} must be a Player (MinimaxQPlayer, RandomPlayer, ...), "
            f"got {type(player).__name__}"
        )
    if isinstance(player, _Learner):
        return (
            player.Q,
            player.V,
            player.pi,
            player.alpha,
            player.decay,
            player.explore,
            player.gamma,
        )
    pi = check_policy(player.policy_table(), f"{name}.policy_table()")
    return np.ones((1, 1, 1)), np.ones(1), pi, 0.0, 1.0, 0.0, 0.0


def _play(
    player_a: Player, player_b: Player, steps: int, seed, draw_prob: float, own_goals: bool
) -> TrainStats:
    if player_a is player_b:
        raise ValueError("player_a and player_b must be two objects (self-play uses two learners)")
    soccer._check_prob(draw_prob, "draw_prob")
    steps = _check_steps(steps)
    next_state, reward_a = soccer.transition_table(bool(own_goals))
    Q_a, V_a, pi_a, alpha_a, decay_a, explore_a, gamma_a = _side_arrays(player_a, "player_a")
    Q_b, V_b, pi_b, alpha_b, decay_b, explore_b, gamma_b = _side_arrays(player_b, "player_b")
    params = np.array(
        [alpha_a, alpha_b, decay_a, decay_b, explore_a, explore_b, gamma_a, gamma_b, draw_prob]
    )
    kinds = np.array([player_a.kind, player_b.kind], dtype=np.int64)
    counts = np.zeros(4, dtype=np.int64)
    numba_seed = int(make_rng(seed).integers(2**31 - 1))
    starts = np.array(soccer.START_STATES, dtype=np.int64)
    alpha_a, alpha_b = _run(
        next_state,
        reward_a,
        starts,
        kinds,
        Q_a,
        V_a,
        pi_a,
        Q_b,
        V_b,
        pi_b,
        params,
        steps,
        numba_seed,
        counts,
    )
    for player, alpha in ((player_a, alpha_a), (player_b, alpha_b)):
        if isinstance(player, _Learner):
            player.alpha = float(alpha)
            player.steps_trained += steps
    return TrainStats(steps, int(counts[0]), int(counts[1]), int(counts[2]), int(counts[3]))


def train(
    player_a: Player,
    player_b: Player,
    *,
    steps: int,
    seed: int | np.random.Generator,
    draw_prob: float = 0.1,
    own_goals: bool = False,
) -> TrainStats:
    """Play `steps` steps of soccer, training in place whichever players learn (compiled loop).

    Calling it again continues training where it stopped (alpha keeps decaying).
    """
    return _play(player_a, player_b, steps, seed, draw_prob, own_goals)


@dataclass(frozen=True)
class MatchResult:
    """Littman's test from A's side: `wins`, `losses`, `draws`, `games` ended by a goal
    (wins + losses) within `steps` steps, and `percent_won` = 100 wins / games (nan when no
    game ended with a goal)."""

    steps: int
    wins: int
    losses: int
    draws: int
    games: int
    percent_won: float


def play_match(
    policy_a,
    policy_b,
    *,
    steps: int = 100_000,
    draw_prob: float = 0.1,
    seed: int | np.random.Generator,
    own_goals: bool = False,
) -> MatchResult:
    """Littman's test: two frozen policies (arrays (800, 5) or players) play `steps` steps."""
    player_a = FixedPlayer(_as_policy(policy_a, "policy_a"))
    player_b = FixedPlayer(_as_policy(policy_b, "policy_b"))
    stats = _play(player_a, player_b, steps, seed, draw_prob, own_goals)
    games = stats.goals_a + stats.goals_b
    percent = 100.0 * stats.goals_a / games if games else float("nan")
    return MatchResult(steps, stats.goals_a, stats.goals_b, stats.draws, games, percent)


def challenger_test(
    policy,
    side: str,
    *,
    train_steps: int = 1_000_000,
    test_steps: int = 100_000,
    draw_prob: float = 0.1,
    seed: int | np.random.Generator,
    own_goals: bool = False,
) -> MatchResult:
    """Littman's challenger: freeze `policy` on `side`, Q-learn a challenger against it (as QR
    learns: explore 0.2, gamma 0.9, alpha decayed to 0.01 over `train_steps`), then test.

    Returns the match from the frozen policy's point of view (its wins, losses, % won).
    """
    side = _check_side(side)
    train_steps = _check_steps(train_steps, "train_steps")
    test_steps = _check_steps(test_steps, "test_steps")
    rng = make_rng(seed)
    frozen = FixedPlayer(_as_policy(policy, "policy"))
    challenger = QLearningPlayer(decay=decay_for(max(train_steps, 1)))
    pair = (frozen, challenger) if side == "A" else (challenger, frozen)
    _play(*pair, train_steps, rng, draw_prob, own_goals)
    match = play_match(
        pair[0], pair[1], steps=test_steps, draw_prob=draw_prob, seed=rng, own_goals=own_goals
    )
    if side == "A":
        return match
    percent = 100.0 * match.losses / match.games if match.games else float("nan")
    return MatchResult(match.steps, match.losses, match.wins, match.draws, match.games, percent)


def _one_step(values_a: np.ndarray, gamma: float, own_goals: bool) -> np.ndarray:
    """Q(s, a, b) = E_order[r_A + gamma * V_A(s')] with V = 0 past a goal: (800, 5, 5)."""
    next_state, reward_a = soccer.transition_table(bool(own_goals))
    continuation = np.where(next_state < 0, 0.0, values_a[np.maximum(next_state, 0)])
    return (reward_a + gamma * continuation).mean(axis=-1)


def best_response(
    policy, side: str, *, gamma: float = 0.9, own_goals: bool = False, tol: float = 1e-10
) -> tuple[np.ndarray, np.ndarray]:
    """The exact best response to `policy` frozen on `side`, by value iteration.

    The responder (the other side) maximises its discounted return (gamma 0.9, +1 for its goal,
    -1 for the frozen side's goal), which is what Littman's challenger learns. Returns
    (deterministic response policy (800, 5), the responder's values V (800,)).
    """
    side = _check_side(side)
    gamma = _check_gamma(gamma)
    pi = _as_policy(policy, "policy")
    sign = -1.0 if side == "A" else 1.0  # the responder's payoffs are sign * A's payoffs
    V = np.zeros(N_STATES)
    for _ in range(10_000):
        Q = sign * _one_step(sign * V, gamma, own_goals)  # the responder's Q over (s, a, b)
        Q_resp = np.einsum("sa,sab->sb", pi, Q) if side == "A" else np.einsum("sb,sab->sa", pi, Q)
        V_new = Q_resp.max(axis=1)
        done = np.max(np.abs(V_new - V)) < tol
        V = V_new
        if done:
            break
    response = np.zeros((N_STATES, N_ACTIONS))
    response[np.arange(N_STATES), Q_resp.argmax(axis=1)] = 1.0
    return response, V


@dataclass(frozen=True)
class Outcome:
    """Exact per-game outcome from the start distribution: probabilities that A wins, B wins,
    the game is drawn; the mean game length in steps; `percent_won` = 100 P(A) / (P(A) + P(B))."""

    p_a: float
    p_b: float
    p_draw: float
    mean_length: float
    percent_won: float


def match_outcome(
    policy_a, policy_b, *, draw_prob: float = 0.1, own_goals: bool = False
) -> Outcome:
    """The exact outcome of a game between two frozen policies (no sampling): the absorbing
    Markov chain of the board over the 760 reachable states, solved with one linear system for
    the three quantities. With `draw_prob=0` a pair of policies that can play forever without a
    goal has no finite game length; the solve then fails with a ValueError."""
    draw_prob = soccer._check_prob(draw_prob, "draw_prob")
    pi_a = _as_policy(policy_a, "policy_a")
    pi_b = _as_policy(policy_b, "policy_b")
    next_state, reward_a = soccer.transition_table(bool(own_goals))
    weight = 0.5 * pi_a[:, :, None, None] * pi_b[:, None, :, None] * np.ones((1, 1, 1, 2))
    rows = np.broadcast_to(np.arange(N_STATES)[:, None, None, None], next_state.shape)
    play = next_state >= 0
    P = np.bincount(
        rows[play] * N_STATES + next_state[play],
        weights=weight[play],
        minlength=N_STATES * N_STATES,
    ).reshape(N_STATES, N_STATES)
    goal_a = (weight * (reward_a > 0)).sum(axis=(1, 2, 3))
    goal_b = (weight * (reward_a < 0)).sum(axis=(1, 2, 3))
    # the unreachable states (both players on one square) only lead to themselves: leave them out
    valid = soccer.VALID
    system = np.eye(int(valid.sum())) - (1.0 - draw_prob) * P[np.ix_(valid, valid)]
    rhs = np.stack([goal_a, goal_b, np.ones(N_STATES)], axis=1)[valid]
    try:
        solved = np.linalg.solve(system, rhs)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"with draw_prob={draw_prob} these policies can play forever without a goal"
        ) from None
    start = np.searchsorted(np.flatnonzero(valid), soccer.START_STATES)
    # the linear solve can leave -1e-17 where a probability is 0
    p_a, p_b, length = solved[start].mean(axis=0)
    p_a, p_b = max(p_a, 0.0), max(p_b, 0.0)
    decided = p_a + p_b
    return Outcome(
        float(p_a),
        float(p_b),
        float(max(1.0 - decided, 0.0)),
        float(length),
        float(100.0 * p_a / decided) if decided > 0 else float("nan"),
    )


def worst_case(
    policy, side: str, *, draw_prob: float = 0.1, gamma: float = 0.9, own_goals: bool = False
) -> float:
    """Exploitability without learning noise: the % won (of goal-ended games, exactly) by
    `policy` on `side` against its exact `best_response`.

    That response maximises the responder's discounted return, i.e. its P(win) - P(loss) when
    gamma = 1 - draw_prob (the defaults), as Littman's challenger tries to. A responder aiming
    at the ratio wins / (wins + losses) itself, e.g. by playing for draws, could push the %
    won lower. Against a minimax policy no opponent does better than 50% (its margin
    P(win) - P(loss) is at most the game's value at the start, 0), so there the two agree.
    """
    side = _check_side(side)
    response, _ = best_response(policy, side, gamma=gamma, own_goals=own_goals)
    pair = (policy, response) if side == "A" else (response, policy)
    outcome = match_outcome(*pair, draw_prob=draw_prob, own_goals=own_goals)
    return outcome.percent_won if side == "A" else 100.0 - outcome.percent_won


@njit(cache=True)
def _solve_states(Q):
    """Solve the matrix game Q[s] (5 x 5) of every state: (pi_a (800, 5), pi_b (800, 5), V)."""
    n = Q.shape[0]
    pi_a = np.empty((n, Q.shape[1]))
    pi_b = np.empty((n, Q.shape[2]))
    V = np.empty(n)
    for s in range(n):
        p, q, v, _, _ = _solve(Q[s])
        pi_a[s] = p
        pi_b[s] = q
        V[s] = v
    return pi_a, pi_b, V


@dataclass(frozen=True)
class ShapleySolution:
    """The minimax solution of the whole game: A's and B's policies (800, 5), A's values V
    (800,), the value iterations used."""

    policy_a: np.ndarray
    policy_b: np.ndarray
    V: np.ndarray
    iterations: int


def shapley_minimax(
    *, gamma: float = 0.9, own_goals: bool = False, tol: float = 1e-9
) -> ShapleySolution:
    """Shapley's (1953) value iteration V(s) <- val[Q(s, ., .)] with
    Q(s, a, b) = E[r_A + gamma V(s')], every matrix game solved exactly."""
    gamma = _check_gamma(gamma)
    V = np.zeros(N_STATES)
    iterations, change = 0, np.inf
    while change >= tol and iterations < 10_000:
        Q = np.ascontiguousarray(_one_step(V, gamma, own_goals))
        pi_a, pi_b, V_new = _solve_states(Q)
        change = np.max(np.abs(V_new - V))
        V = V_new
        iterations += 1
    return ShapleySolution(pi_a, pi_b, V, iterations)


SETTINGS = ("MR", "MM", "QR", "QQ")


def make_players(setting: str, *, steps: int, **learner_kwargs) -> tuple[Player, Player]:
    """The paper's four settings: minimax-Q (M) or Q-learning (Q) as player A, trained against a
    random player (R) or against a second learner of its kind. Alpha decays to 0.01 over
    `steps` (the paper's 0.9999954 at 10^6 steps)."""
    if setting not in SETTINGS:
        raise ValueError(f"setting must be one of {', '.join(SETTINGS)}, got {setting!r}")
    cls = MinimaxQPlayer if setting[0] == "M" else QLearningPlayer
    kwargs = {"decay": decay_for(max(steps, 1)), **learner_kwargs}
    opponent = RandomPlayer() if setting[1] == "R" else cls(**kwargs)
    return cls(**kwargs), opponent


def learning_curve(
    setting: str,
    *,
    steps: int,
    checkpoints: int,
    seed: int,
    draw_prob: float = 0.1,
    **learner_kwargs,
) -> dict[str, np.ndarray]:
    """Train a setting's player A in `checkpoints` chunks; after each, evaluate it exactly:
    % won against a random B and against its best response. Returns arrays "steps",
    "vs_random", "worst_case" and the trained "player"."""
    steps = _check_steps(steps)
    if isinstance(checkpoints, bool) or not isinstance(checkpoints, (int, np.integer)):
        raise ValueError(f"checkpoints must be a positive integer, got {checkpoints!r}")
    if not 1 <= checkpoints <= max(steps, 1):
        raise ValueError(f"checkpoints must be in 1..steps, got {checkpoints}")
    rng = make_rng(seed)
    player_a, player_b = make_players(setting, steps=steps, **learner_kwargs)
    bounds = np.linspace(0, steps, checkpoints + 1).astype(int)
    uniform = RandomPlayer()
    vs_random, worst = [], []
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        train(player_a, player_b, steps=int(hi - lo), seed=rng, draw_prob=draw_prob)
        vs_random.append(match_outcome(player_a, uniform, draw_prob=draw_prob).percent_won)
        worst.append(worst_case(player_a, "A", draw_prob=draw_prob))
    return {
        "steps": bounds[1:],
        "vs_random": np.array(vs_random),
        "worst_case": np.array(worst),
        "player": player_a,
    }


# the sensitivity experiment: each of MR's parameters varied alone, around the paper's values
SENSITIVITY = {"gamma": (0.5, 0.9, 0.99), "explore": (0.05, 0.2, 0.5)}


def sensitivity(
    *, steps: int, seed: int, draw_prob: float = 0.1, progress=None
) -> dict[str, dict[str, float]]:
    """MR trained once per value in `SENSITIVITY` (the other parameters at the paper's values,
    the same `seed` for every run) and evaluated exactly at the end. Returns
    {"gamma=0.5": {"vs_random": %, "worst_case": %}, ...}. `progress`: optional loop wrapper."""
    variants = [(name, value) for name, values in SENSITIVITY.items() for value in values]
    results = {}
    for name, value in progress(variants) if progress else variants:
        curve = learning_curve(
            "MR", steps=steps, checkpoints=1, seed=seed, draw_prob=draw_prob, **{name: value}
        )
        results[f"{name}={value}"] = {
            "vs_random": float(curve["vs_random"][-1]),
            "worst_case": float(curve["worst_case"][-1]),
        }
    return results


def evaluate(
    player: Player,
    *,
    seed: int | np.random.Generator,
    test_steps: int = 100_000,
    challenger_steps: int = 1_000_000,
    draw_prob: float = 0.1,
) -> dict[str, float]:
    """Littman's Table 3 for one trained player A: % won vs random, vs the hand-built player and
    vs a challenger (sampled tests of `test_steps` steps), plus the exact worst case."""
    rng = make_rng(seed)
    policy = player.policy_table()
    return {
        "vs_random": play_match(
            policy, RandomPlayer(), steps=test_steps, draw_prob=draw_prob, seed=rng
        ).percent_won,
        "vs_hand_built": play_match(
            policy, HandBuiltPlayer("B"), steps=test_steps, draw_prob=draw_prob, seed=rng
        ).percent_won,
        "vs_challenger": challenger_test(
            policy,
            "A",
            train_steps=challenger_steps,
            test_steps=test_steps,
            draw_prob=draw_prob,
            seed=rng,
        ).percent_won,
        "worst_case": worst_case(policy, "A", draw_prob=draw_prob),
    }


# Littman (1994), Table 3: % won by each trained policy
PUBLISHED_TABLE3 = {
    "MR": {"vs_random": 99.3, "vs_challenger": 35.0},
    "MM": {"vs_random": 99.3, "vs_challenger": 37.5},
    "QR": {"vs_random": 99.4, "vs_challenger": 0.0},
    "QQ": {"vs_random": 99.5, "vs_challenger": 0.0},
}


def table3(
    *,
    steps: int,
    seeds: Sequence[int],
    test_steps: int = 100_000,
    challenger_steps: int = 1_000_000,
    checkpoints: int = 1,
    progress=None,
) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, list[dict]]]:
    """Train every setting once per seed (with `learning_curve`) and `evaluate` it.

    Returns (table, curves): table[setting][metric] is an array over seeds; curves[setting] the
    list of learning curves, one per seed. `progress`: optional wrapper for the job loop.
    """
    jobs = [(setting, seed) for setting in SETTINGS for seed in seeds]
    results: dict[str, dict[str, list]] = {s: {} for s in SETTINGS}
    curves: dict[str, list[dict]] = {s: [] for s in SETTINGS}
    for setting, seed in progress(jobs) if progress else jobs:
        rng = make_rng(seed)
        curve = learning_curve(setting, steps=steps, checkpoints=checkpoints, seed=rng)
        scores = evaluate(
            curve.pop("player"), seed=rng, test_steps=test_steps, challenger_steps=challenger_steps
        )
        curves[setting].append(curve)
        for key, value in scores.items():
            results[setting].setdefault(key, []).append(value)
    table = {s: {k: np.array(v) for k, v in m.items()} for s, m in results.items()}
    return table, curves
