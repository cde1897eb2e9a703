"""The certified zero-sum solver against closed forms, scipy's linprog and its own certificate."""

import numpy as np
import pytest

from rlpractice import games
from rlpractice.games import certified_solution, solve_zero_sum, solve_zero_sum_linprog


def _families(rng, n_per_family):
    """Random, tie-heavy, integer, saddle-point and near-degenerate games of sizes 1..6."""
    for _ in range(n_per_family):
        m, n = rng.integers(1, 7, size=2)
        yield "random", rng.normal(size=(m, n))
        yield "ties", rng.choice([0.0, 0.5, 1.0], size=(m, n))
        yield "integer", rng.integers(-3, 4, size=(m, n)).astype(float)
        # a saddle point at (i, j) with value 0.5: the rest of row i >= 1, of column j <= -1
        saddle = rng.normal(size=(m, n))
        i, j = rng.integers(m), rng.integers(n)
        saddle[i, :] = np.abs(saddle[i, :]) + 1.0
        saddle[:, j] = -np.abs(saddle[:, j]) - 1.0
        saddle[i, j] = 0.5
        yield "saddle", saddle
        near = rng.integers(0, 3, size=(m, n)) + 1e-10 * rng.normal(size=(m, n))
        yield "near-degenerate", near


def _guaranteed(M, pi):
    return (pi @ M).min()


def test_rock_paper_scissors():
    M = np.array([[0, -1, 1], [1, 0, -1], [-1, 1, 0]], dtype=float)
    pi, v = solve_zero_sum(M)
    np.testing.assert_allclose(pi, [1 / 3, 1 / 3, 1 / 3], atol=1e-12)
    assert v == pytest.approx(0.0, abs=1e-12)


def test_closed_forms():
    # 2 x 2 without a saddle point: pi_1 = (d - c) / (a - b - c + d), v = (ad - bc) / (a-b-c+d)
    a, b, c, d = 3.0, -1.0, -2.0, 1.0
    pi, v = solve_zero_sum([[a, b], [c, d]])
    assert pi[0] == pytest.approx((d - c) / (a - b - c + d))
    assert v == pytest.approx((a * d - b * c) / (a - b - c + d))
    # a pure saddle point
    pi, v = solve_zero_sum([[4.0, 2.0, 5.0], [1.0, 0.0, 7.0]])
    np.testing.assert_allclose(pi, [1.0, 0.0])
    assert v == pytest.approx(2.0)
    # one row, one column, a constant game
    assert solve_zero_sum([[1.0, -2.0, 3.0]])[1] == pytest.approx(-2.0)
    assert solve_zero_sum([[1.0], [-2.0]])[1] == pytest.approx(1.0)
    pi, v = solve_zero_sum(np.full((5, 5), 0.7))
    assert v == pytest.approx(0.7) and pi.sum() == pytest.approx(1.0)


def test_against_linprog_on_thousands_of_hard_games():
    rng = np.random.default_rng(2026)
    count = 0
    for family, M in _families(rng, 200):
        pi, v = solve_zero_sum(M)
        _, v_ref = solve_zero_sum_linprog(M)
        assert pi.min() >= 0 and pi.sum() == pytest.approx(1.0, abs=1e-12)
        assert v == pytest.approx(v_ref, abs=1e-7), (family, M)
        # pi is optimal: it guarantees the reference value
        assert _guaranteed(M, pi) >= v_ref - 1e-7, (family, M)
        count += 1
    assert count == 1000


def test_every_answer_carries_a_valid_certificate():
    # without linprog, so many more games: recompute both bounds independently in numpy
    rng = np.random.default_rng(7)
    methods = set()
    for _family, M in _families(rng, 2000):
        sol = certified_solution(M)
        lower = (sol.row @ M).min()
        upper = (M @ sol.column).max()
        assert sol.column.min() >= 0 and sol.column.sum() == pytest.approx(1.0)
        assert upper - lower <= games.GAP_TOL * max(1.0, np.abs(M).max()) + 1e-15
        assert sol.value == pytest.approx(lower, abs=1e-12)
        methods.add(sol.method)
    assert "simplex" in methods


def test_large_payoffs_stay_certified():
    rng = np.random.default_rng(3)
    for _ in range(50):
        M = 1e6 * rng.normal(size=(5, 5))
        sol = certified_solution(M)
        _, v_ref = solve_zero_sum_linprog(M)
        assert sol.value == pytest.approx(v_ref, rel=1e-7, abs=1e-3)


def test_kernel_fallback_is_exact_on_its_own():
    rng = np.random.default_rng(11)
    for _family, M in _families(rng, 60):
        M = np.ascontiguousarray(M, dtype=float)
        pi, q, gap = games._kernels(M)
        _, v_ref = solve_zero_sum_linprog(M)
        assert gap <= 1e-8
        assert _guaranteed(M, pi) == pytest.approx(v_ref, abs=1e-7)


def test_failed_certificate_falls_back(monkeypatch):
    M = np.array([[0, -1, 1], [1, 0, -1], [-1, 1, 0]], dtype=float)

    def broken(M):  # a solver whose answer fails the certificate
        m, n = M.shape
        return np.eye(m)[0], np.eye(n)[0], 0.0, 1.0, 0

    monkeypatch.setattr(games, "_solve", broken)
    sol = certified_solution(M)
    assert sol.method == "linprog"
    np.testing.assert_allclose(sol.row, [1 / 3] * 3, atol=1e-6)


def test_bad_matrices_are_rejected():
    for bad in (np.ones(3), np.ones((0, 2)), [[1.0, np.nan]], [[np.inf]]):
        with pytest.raises(ValueError, match="M"):
            solve_zero_sum(bad)
