"""Minimax-Q and Q-learning players, Littman's tests and the exact evaluations."""

import numpy as np
import pytest

from rlpractice import marl, soccer
from rlpractice.games import solve_zero_sum_linprog
from rlpractice.soccer import EAST, STAND, WEST, cell, encode

START = list(soccer.START_STATES)


@pytest.fixture(scope="module")
def shapley():
    return marl.shapley_minimax()


@pytest.fixture(scope="module")
def trained():
    """MR and QR after 500k steps (fixed seeds): enough for minimax-Q to resist a challenger."""
    players = {}
    for setting, seed in (("MR", 0), ("QR", 1)):
        player_a, player_b = marl.make_players(setting, steps=500_000)
        marl.train(player_a, player_b, steps=500_000, seed=seed)
        players[setting] = player_a
    return players


def _reference_update(kind, Q, V, pi, s, a, o, r, s_next, alpha, gamma):
    """Figure 1 of Littman (1994) in plain numpy, with scipy's linprog for the matrix game."""
    target = r if s_next < 0 else r + gamma * V[s_next]
    if kind == marl._MINIMAX_Q:
        Q[s, a, o] = (1 - alpha) * Q[s, a, o] + alpha * target
        _, V[s] = solve_zero_sum_linprog(Q[s])
    else:
        Q[s, a, 0] = (1 - alpha) * Q[s, a, 0] + alpha * target
        V[s] = Q[s, :, 0].max()
        best = Q[s, :, 0] == V[s]
        pi[s] = best / best.sum()


@pytest.mark.parametrize("kind", [marl._MINIMAX_Q, marl._Q_LEARNING])
def test_compiled_update_is_littmans_figure_1(kind):
    rng = np.random.default_rng(0)
    n_opp = 5 if kind == marl._MINIMAX_Q else 1
    Q, V, pi = np.ones((800, 5, n_opp)), np.ones(800), np.full((800, 5), 0.2)
    Q_ref, V_ref, pi_ref = Q.copy(), V.copy(), pi.copy()
    T, basis, q = np.empty((6, 11)), np.empty(5, dtype=np.int64), np.full((800, 5), 0.2)
    states = [10, 11, 12]  # a few states, so that updates pile up on the same matrix games
    for step in range(300):
        s = int(rng.choice(states))
        a, o = int(rng.integers(5)), int(rng.integers(n_opp))
        goal = rng.random() < 0.2
        r = float(rng.choice([-1.0, 1.0])) if goal else 0.0
        s_next = -1 if goal else int(rng.choice(states))
        alpha = 0.9**step
        marl._learn(kind, Q, V, pi, q, s, a, o, r, s_next, alpha, 0.9, T, basis)
        _reference_update(kind, Q_ref, V_ref, pi_ref, s, a, o, r, s_next, alpha, 0.9)
        np.testing.assert_allclose(Q, Q_ref, atol=1e-7)
        np.testing.assert_allclose(V, V_ref, atol=1e-7)
        if kind == marl._MINIMAX_Q:
            # pi(s) is optimal for the matrix game: it guarantees the value V(s)
            assert (pi[s] @ Q[s]).min() == pytest.approx(V_ref[s], abs=1e-7)
        else:
            np.testing.assert_array_equal(pi, pi_ref)


def test_first_update_from_littmans_initial_values():
    player_a, player_b = marl.MinimaxQPlayer(), marl.RandomPlayer()
    marl.train(player_a, player_b, steps=1, seed=3)
    changed = np.argwhere(player_a.Q != 1.0)
    assert len(changed) == 1  # Q, V start at 1; one step touches one entry
    s, a, o = changed[0]
    assert s in START
    # alpha = 1, no goal can be scored from the start: Q = 0 + 0.9 * V(s') = 0.9
    assert player_a.Q[s, a, o] == pytest.approx(0.9)
    # the matrix game now avoids row a, keeping the value 1
    assert player_a.V[s] == pytest.approx(1.0) and player_a.pi[s, a] == pytest.approx(0.0)
    assert player_a.alpha == pytest.approx(marl.LITTMAN_DECAY)


def test_alpha_decay_and_resumed_training():
    player_a, player_b = marl.make_players("MM", steps=2000)
    marl.train(player_a, player_b, steps=1000, seed=0)
    marl.train(player_a, player_b, steps=1000, seed=1)
    assert player_a.alpha == pytest.approx(0.01) and player_b.alpha == pytest.approx(0.01)
    assert player_a.steps_trained == 2000
    assert marl.decay_for(10**6) == pytest.approx(marl.LITTMAN_DECAY, abs=1e-7)


def test_training_is_deterministic_given_the_seed():
    tables = []
    for seed in (5, 5, 6):
        player_a, player_b = marl.make_players("MR", steps=5000)
        stats = marl.train(player_a, player_b, steps=5000, seed=seed)
        tables.append(player_a.Q.copy())
        assert stats.goals_a + stats.goals_b + stats.draws > 0
    np.testing.assert_array_equal(tables[0], tables[1])
    assert not np.array_equal(tables[0], tables[2])


def test_draws_reset_the_board_but_the_update_bootstraps():
    # every step is a draw: each update starts from a start state and, with the real next
    # state's V = 1, learns about 0.9; cutting the bootstrap at a draw would learn 0
    player_a = marl.MinimaxQPlayer(decay=1.0)
    stats = marl.train(player_a, marl.RandomPlayer(), steps=2000, seed=0, draw_prob=1.0)
    assert stats.draws == 2000 and stats.goals_a == stats.goals_b == 0
    visited = player_a.Q[START] != 1.0
    assert visited.sum() > 20
    assert player_a.Q[START][visited].min() > 0.5
    untouched = np.ones(800, dtype=bool)
    untouched[START] = False
    assert np.all(player_a.Q[untouched] == 1.0)


def test_every_player_gives_a_valid_policy_table():
    players = [
        marl.RandomPlayer(),
        marl.HandBuiltPlayer("A"),
        marl.HandBuiltPlayer("B"),
        marl.MinimaxQPlayer(),
        marl.QLearningPlayer(),
        marl.FixedPlayer(np.eye(5)[np.zeros(800, dtype=int)]),
    ]
    for player in players:
        table = player.policy_table()
        assert table.shape == (800, 5)
        np.testing.assert_allclose(table.sum(axis=1), 1.0)


def test_hand_built_rules():
    hand_a, hand_b = marl.HandBuiltPlayer("A"), marl.HandBuiltPlayer("B")

    def action(player, a, b, ball):
        return int(player.policy_table()[encode(cell(*a), cell(*b), ball)].argmax())

    assert action(hand_a, (1, 0), (3, 3), 0) == WEST  # shoot
    assert action(hand_a, (0, 0), (3, 3), 0) == soccer.SOUTH  # into the goal mouth
    assert action(hand_a, (1, 2), (1, 1), 0) == soccer.SOUTH  # sidestep the defender
    assert action(hand_b, (0, 0), (2, 4), 1) == EAST  # B shoots east
    # B defends: walks to the square west of A (A's way to its goal), then stands
    assert action(hand_b, (1, 3), (1, 0), 0) == EAST
    assert action(hand_b, (1, 3), (1, 2), 0) == STAND


def test_hand_built_beats_random_and_sampled_match_agrees_with_exact_outcome():
    hand, random = marl.HandBuiltPlayer("A"), marl.RandomPlayer()
    exact = marl.match_outcome(hand, random)
    assert exact.percent_won > 90
    assert exact.p_a + exact.p_b + exact.p_draw == pytest.approx(1.0)
    match = marl.play_match(hand, random, steps=200_000, seed=0)
    p = exact.percent_won / 100
    assert abs(match.percent_won / 100 - p) < 5 * np.sqrt(p * (1 - p) / match.games)
    n_games = match.games + match.draws
    p_draw = exact.p_draw
    assert abs(match.draws / n_games - p_draw) < 5 * np.sqrt(p_draw * (1 - p_draw) / n_games)
    assert abs(200_000 / n_games - exact.mean_length) < 0.05 * exact.mean_length


def test_best_response_is_exact(shapley):
    random = marl.RandomPlayer()
    response, V = marl.best_response(random, "A")
    # with gamma = 1 - draw_prob, the responder's discounted return is P(win) - P(loss)
    outcome = marl.match_outcome(random, response)
    assert V[START].mean() == pytest.approx(outcome.p_b - outcome.p_a, abs=1e-8)
    for other in (random, marl.HandBuiltPlayer("B")):
        o = marl.match_outcome(random, other)
        assert o.p_b - o.p_a <= outcome.p_b - outcome.p_a + 1e-12
    # the same from the other side
    response_a, V_a = marl.best_response(marl.HandBuiltPlayer("B"), "B")
    o = marl.match_outcome(response_a, marl.HandBuiltPlayer("B"))
    assert V_a[START].mean() == pytest.approx(o.p_a - o.p_b, abs=1e-8)


def test_best_response_to_the_minimax_policy_concedes_exactly_the_value(shapley):
    # a saddle point: against Shapley's policy the best response gets minus the value of the
    # game in every reachable state, on either side (a wrong backup or sign breaks this)
    valid = soccer.VALID
    _, V_b = marl.best_response(shapley.policy_a, "A")
    np.testing.assert_allclose(V_b[valid], -shapley.V[valid], atol=1e-8)
    _, V_a = marl.best_response(shapley.policy_b, "B")
    np.testing.assert_allclose(V_a[valid], shapley.V[valid], atol=1e-8)


def test_match_outcome_without_draws_and_by_symmetry():
    # random against random: the half-turn symmetry gives both sides the same chances, and
    # without draws every game ends with a goal
    random = marl.RandomPlayer()
    o = marl.match_outcome(random, random, draw_prob=0.0)
    assert o.p_a == pytest.approx(0.5, abs=1e-9) and o.p_draw == pytest.approx(0.0, abs=1e-9)
    assert o.percent_won == pytest.approx(50.0, abs=1e-6)
    # every game a draw after one step
    o = marl.match_outcome(random, random, draw_prob=1.0)
    assert o.mean_length == pytest.approx(1.0) and o.p_draw == pytest.approx(1.0)
    stand = np.eye(5)[np.full(800, soccer.STAND)]
    with pytest.raises(ValueError, match="draw_prob"):
        marl.match_outcome(stand, stand, draw_prob=0.0)  # nobody moves: no game ever ends


def test_shapley_minimax_is_the_games_solution(shapley):
    # the board is symmetric under a half turn with the players swapped: the value is 0
    assert shapley.V[START].mean() == pytest.approx(0.0, abs=1e-9)
    assert shapley.V[START[0]] > 0  # having the ball is worth something
    # minimax policies cannot be exploited: their worst case is exactly half of the games
    assert marl.worst_case(shapley.policy_a, "A") == pytest.approx(50.0, abs=1e-4)
    assert marl.worst_case(shapley.policy_b, "B") == pytest.approx(50.0, abs=1e-4)
    # Bellman's equation holds: V(s) is the value of the matrix game built from V
    Q = marl._one_step(shapley.V, 0.9, False)
    rng = np.random.default_rng(0)
    for s in rng.choice(np.flatnonzero(soccer.VALID), 25, replace=False):
        assert solve_zero_sum_linprog(Q[s])[1] == pytest.approx(shapley.V[s], abs=1e-7)


def test_minimax_q_beats_random_and_resists_challengers_where_q_learning_does_not(trained):
    mr, qr = trained["MR"], trained["QR"]
    random = marl.RandomPlayer()
    assert marl.match_outcome(mr, random).percent_won > 90  # about 97 here
    assert marl.match_outcome(qr, random).percent_won > 95  # about 99 here
    mr_worst, qr_worst = marl.worst_case(mr, "A"), marl.worst_case(qr, "A")
    assert qr_worst < 1.0  # deterministic Q-learning is fully exploitable
    assert mr_worst > 5.0  # about 17 here
    assert mr_worst > qr_worst + 5.0


def test_challenger_finds_what_the_exact_best_response_finds(trained, shapley):
    qr = trained["QR"]
    beaten = marl.challenger_test(qr, "A", train_steps=200_000, test_steps=20_000, seed=0)
    assert beaten.percent_won < 5
    # a challenger cannot do better than the exact best response: minimax keeps about 50%
    held = marl.challenger_test(
        shapley.policy_b, "B", train_steps=200_000, test_steps=50_000, seed=1
    )
    assert held.percent_won > 40


def test_learner_on_side_b_uses_absolute_directions():
    q_b = marl.QLearningPlayer(decay=marl.decay_for(200_000))
    marl.train(marl.RandomPlayer(), q_b, steps=200_000, seed=0)
    assert marl.match_outcome(marl.RandomPlayer(), q_b).percent_won < 10
    assert marl.play_match(marl.RandomPlayer(), q_b, steps=20_000, seed=0).percent_won < 10


def test_sensitivity_varies_one_parameter_at_a_time():
    results = marl.sensitivity(steps=3000, seed=4)
    assert list(results) == [
        f"{name}={value}" for name, values in marl.SENSITIVITY.items() for value in values
    ]
    # gamma=0.9 and explore=0.2 are both the paper's setting, trained from the same seed
    assert results["gamma=0.9"] == results["explore=0.2"]
    assert results["gamma=0.5"] != results["gamma=0.9"]


def test_bad_inputs_name_the_argument():
    good = np.full((800, 5), 0.2)
    with pytest.raises(ValueError, match="policy"):
        marl.FixedPlayer(np.full((800, 4), 0.25))
    bad_rows = good.copy()
    bad_rows[7] = [0.5, 0.5, 0.5, 0.0, 0.0]
    with pytest.raises(ValueError, match="policy.*row 7"):
        marl.FixedPlayer(bad_rows)
    negative = good.copy()
    negative[0] = [1.2, -0.2, 0, 0, 0]
    with pytest.raises(ValueError, match="policy"):
        marl.check_policy(negative)
    with pytest.raises(ValueError, match="policy_b"):
        marl.play_match(good, good[:, :3], steps=10, seed=0)
    with pytest.raises(ValueError, match="side"):
        marl.worst_case(good, "C")
    with pytest.raises(ValueError, match="steps"):
        marl.train(marl.MinimaxQPlayer(), marl.RandomPlayer(), steps=-1, seed=0)
    player = marl.MinimaxQPlayer()
    with pytest.raises(ValueError, match="player_a and player_b"):
        marl.train(player, player, steps=1, seed=0)
    with pytest.raises(ValueError, match="player_b"):
        marl.train(player, good, steps=1, seed=0)
    with pytest.raises(ValueError, match="gamma"):
        marl.MinimaxQPlayer(gamma=1.5)
    with pytest.raises(ValueError, match="setting"):
        marl.make_players("XX", steps=10)
    with pytest.raises(ValueError, match="draw_prob"):
        marl.play_match(good, good, steps=10, seed=0, draw_prob=2.0)
    with pytest.raises(ValueError, match="draw_prob"):
        marl.match_outcome(good, good, draw_prob=-0.1)
    for gamma in (1.0, -0.5):
        with pytest.raises(ValueError, match="gamma"):
            marl.best_response(good, "A", gamma=gamma)
    with pytest.raises(ValueError, match="gamma"):
        marl.worst_case(good, "B", gamma=1.0)
    with pytest.raises(ValueError, match="gamma"):
        marl.shapley_minimax(gamma=1.0)
    with pytest.raises(ValueError, match="train_steps"):
        marl.challenger_test(good, "A", train_steps=-1, test_steps=10, seed=0)
    with pytest.raises(ValueError, match="test_steps"):
        marl.challenger_test(good, "A", train_steps=10, test_steps=1.5, seed=0)
    for checkpoints in (0, 11):
        with pytest.raises(ValueError, match="checkpoints"):
            marl.learning_curve("MR", steps=10, checkpoints=checkpoints, seed=0)


def test_cli_writes_metrics_and_figures(tmp_path):
    from rlpractice.cli import run_chapter

    metrics = run_chapter("soccer", budget="tiny", out=tmp_path)
    for key in ("table3", "published_table3", "shapley_worst_case", "sensitivity_MR"):
        assert key in metrics
    assert set(metrics["table3"]) == set(marl.SETTINGS)
    assert metrics["shapley_worst_case"] == pytest.approx(50.0, abs=1e-4)
    for name in ("table3.png", "learning_curves.png", "boards.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "metrics.json").exists()
