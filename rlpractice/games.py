"""Exact solutions of two-player zero-sum matrix games: the linear program inside minimax-Q.

The row player picks a mixed strategy `pi` over the rows of `M` (shape (m, n), payoffs to the
row player), the column player a mixed strategy `q` over the columns. The game value is
`v = max_pi min_j (pi^T M)_j = min_q max_i (M q)_i` (von Neumann's minimax theorem).

`solve_zero_sum` runs a small dense simplex (compiled with numba, about a microsecond on a
5 x 5 game) and *certifies* every answer: the row strategy guarantees at least
`lower = min_j (pi^T M)_j`, the column strategy concedes at most `upper = max_i (M q)_i`, and
`lower <= v <= upper` always, so `upper - lower` (the duality gap) bounds the error. When the gap
exceeds the tolerance the solver falls back to an exact enumeration of square kernels
(Shapley & Snow 1950: every extreme optimal strategy pair solves a square nonsingular subsystem),
and, from Python, finally to `scipy.optimize.linprog`. `solve_zero_sum_linprog` is the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

# a certificate holds when upper - lower <= GAP_TOL * max(1, max |M|)
GAP_TOL = 1e-9
_PIVOT_EPS = 1e-9
_MAX_PIVOTS = 200
# Dantzig's rule (most negative reduced cost) for the first pivots: few pivots on typical games;
# then Bland's rule, which cannot cycle on degenerate ones
_DANTZIG_PIVOTS = 20


@dataclass(frozen=True)
class ZeroSumSolution:
    """A certified solution: `row` (m,) and `column` (n,) strategies, `value`, the duality
    `gap` (upper - lower bound on the value) and the `method` that produced it
    ("simplex", "kernel" or "linprog")."""

    row: np.ndarray
    column: np.ndarray
    value: float
    gap: float
    method: str


@njit(cache=True)
def _bounds(M, pi, q):
    """(lower, upper): the value `pi` guarantees and the value `q` concedes."""
    m, n = M.shape
    lower = np.inf
    for j in range(n):
        total = 0.0
        for i in range(m):
            total += pi[i] * M[i, j]
        lower = min(lower, total)
    upper = -np.inf
    for i in range(m):
        total = 0.0
        for j in range(n):
            total += M[i, j] * q[j]
        upper = max(upper, total)
    return lower, upper


@njit(cache=True)
def _certify(M, pi, q):
    """(certified, lower, gap): does the pair (pi, q) solve M within the tolerance?"""
    scale = 1.0
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            scale = max(scale, abs(M[i, j]))
    lower, upper = _bounds(M, pi, q)
    return upper - lower <= GAP_TOL * scale, lower, upper - lower


@njit(cache=True)
def _normalise(x):
    """x clipped at 0 and scaled to sum 1, in place (uniform if nothing is left)."""
    total = 0.0
    for i in range(x.size):
        x[i] = max(x[i], 0.0)
        total += x[i]
    for i in range(x.size):
        x[i] = x[i] / total if total > 0.0 else 1.0 / x.size
    return x


@njit(cache=True)
def _simplex(M, T, basis, pi, q):
    """Dense tableau simplex on the column player's LP, writing pi (m,) and q (n,).

    With M' = M + shift >= 1 (so the value v' > 0): max 1^T y s.t. M' y <= 1, y >= 0. Then
    q = y / sum(y), v' = 1 / sum(y), and the row player's strategy is read off the duals
    (the reduced costs of the slacks). Pivots switch from Dantzig's to Bland's rule after
    `_DANTZIG_PIVOTS`, because Bland's rule never cycles and Q-tables are full of ties
    (degenerate pivots broke a first, Dantzig-only attempt). `T` (m + 1, n + m + 1) and
    `basis` (m,) are workspace, so the training loop allocates nothing per update.
    Returns True if the simplex reached optimality.
    """
    m, n = M.shape
    shift = 1.0 - M.min()
    width = n + m + 1
    T[:] = 0.0
    for i in range(m):
        for j in range(n):
            T[i, j] = M[i, j] + shift
        T[i, n + i] = 1.0
        T[i, width - 1] = 1.0
        basis[i] = n + i
    for j in range(n):
        T[m, j] = -1.0
    ok = False
    for pivots in range(_MAX_PIVOTS):
        enter = -1
        if pivots < _DANTZIG_PIVOTS:
            most_negative = -_PIVOT_EPS
            for j in range(n + m):
                if T[m, j] < most_negative:
                    most_negative = T[m, j]
                    enter = j
        else:
            for j in range(n + m):
                if T[m, j] < -_PIVOT_EPS:
                    enter = j
                    break
        if enter < 0:
            ok = True
            break
        leave = -1
        best = np.inf
        for i in range(m):
            if T[i, enter] > _PIVOT_EPS:
                ratio = T[i, width - 1] / T[i, enter]
                if ratio < best - _PIVOT_EPS or (
                    ratio <= best + _PIVOT_EPS and basis[i] < basis[leave]
                ):
                    best = ratio
                    leave = i
        if leave < 0:
            break  # unbounded: impossible for M' > 0, so numerical trouble
        pivot = T[leave, enter]
        for k in range(width):
            T[leave, k] /= pivot
        for i in range(m + 1):
            if i != leave:
                factor = T[i, enter]
                if factor != 0.0:
                    for k in range(width):
                        T[i, k] -= factor * T[leave, k]
        basis[leave] = enter
    q[:] = 0.0
    for i in range(m):
        if basis[i] < n:
            q[basis[i]] = T[i, width - 1]
        pi[i] = T[m, n + i]
    _normalise(pi)
    _normalise(q)
    return ok


@njit(cache=True)
def _lin_solve(A, b):
    """Gaussian elimination with partial pivoting; (x, ok) with ok False if A is singular."""
    k = A.shape[0]
    U = A.copy()
    x = b.copy()
    for c in range(k):
        p = c
        for r in range(c + 1, k):
            if abs(U[r, c]) > abs(U[p, c]):
                p = r
        if abs(U[p, c]) < 1e-12:
            return x, False
        if p != c:
            for t in range(k):
                U[c, t], U[p, t] = U[p, t], U[c, t]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, k):
            f = U[r, c] / U[c, c]
            for t in range(c, k):
                U[r, t] -= f * U[c, t]
            x[r] -= f * x[c]
    for c in range(k - 1, -1, -1):
        total = x[c]
        for t in range(c + 1, k):
            total -= U[c, t] * x[t]
        x[c] = total / U[c, c]
    return x, True


@njit(cache=True)
def _kernels(M):
    """Exact fallback: try every square submatrix M'[I, J] (Shapley-Snow kernels) of the
    shifted game, solve M'[I,J]^T x = 1 and M'[I,J] y = 1, keep the pair with the smallest
    duality gap. Exponential in min(m, n), so only a fallback. Returns (pi, q, gap)."""
    m, n = M.shape
    shift = 1.0 - M.min()
    best_pi = np.full(m, 1.0 / m)
    best_q = np.full(n, 1.0 / n)
    lo, hi = _bounds(M, best_pi, best_q)
    best_gap = hi - lo
    rows = np.empty(m, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    for mask_i in range(1, 1 << m):
        k = 0
        for i in range(m):
            if mask_i >> i & 1:
                rows[k] = i
                k += 1
        for mask_j in range(1, 1 << n):
            kj = 0
            for j in range(n):
                if mask_j >> j & 1:
                    if kj < k:
                        cols[kj] = j
                    kj += 1
            if kj != k:
                continue
            A = np.empty((k, k))
            for a in range(k):
                for b in range(k):
                    A[a, b] = M[rows[a], cols[b]] + shift
            ones = np.ones(k)
            y, ok_y = _lin_solve(A, ones)
            x, ok_x = _lin_solve(A.T.copy(), ones)
            if not (ok_x and ok_y) or x.min() < -1e-9 or y.min() < -1e-9:
                continue
            pi = np.zeros(m)
            q = np.zeros(n)
            for a in range(k):
                pi[rows[a]] = x[a]
                q[cols[a]] = y[a]
            pi = _normalise(pi)
            q = _normalise(q)
            lo, hi = _bounds(M, pi, q)
            if hi - lo < best_gap:
                best_gap = hi - lo
                best_pi, best_q = pi, q
    return best_pi, best_q, best_gap


@njit(cache=True)
def _solve_into(M, T, basis, pi, q):
    """Certified solution of the game M (m, n) written into pi (m,) and q (n,), with workspace
    T (m + 1, n + m + 1) and basis (m,). Returns (value, gap, method): method 0 simplex,
    1 kernel enumeration; the value is `min_j (pi^T M)_j`, the one `pi` guarantees."""
    ok = _simplex(M, T, basis, pi, q)
    certified, lower, gap = _certify(M, pi, q)
    if ok and certified:
        return lower, gap, 0
    pi_k, q_k, _ = _kernels(M)
    pi[:] = pi_k
    q[:] = q_k
    _, lower, gap = _certify(M, pi, q)
    return lower, gap, 1


@njit(cache=True)
def _solve(M):
    """`_solve_into` with fresh arrays: (pi, q, value, gap, method)."""
    m, n = M.shape
    pi = np.empty(m)
    q = np.empty(n)
    value, gap, method = _solve_into(M, np.empty((m + 1, n + m + 1)), np.empty(m, np.int64), pi, q)
    return pi, q, value, gap, method


def _check_matrix(M) -> np.ndarray:
    M = np.asarray(M, dtype=np.float64)
    if M.ndim != 2 or M.shape[0] == 0 or M.shape[1] == 0:
        raise ValueError(f"M must be a non-empty 2-D payoff matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError("M must hold finite payoffs")
    return np.ascontiguousarray(M)


def solve_zero_sum_linprog(M) -> tuple[np.ndarray, float]:
    """The reference: the row player's maximin LP solved by `scipy.optimize.linprog` (HiGHS).

    max v s.t. (pi^T M)_j >= v for every column j, sum(pi) = 1, pi >= 0.
    Returns (pi (m,), v).
    """
    from scipy.optimize import linprog

    M = _check_matrix(M)
    m, n = M.shape
    c = np.zeros(m + 1)
    c[-1] = -1.0  # variables (pi_1..pi_m, v); maximise v
    A_ub = np.hstack([-M.T, np.ones((n, 1))])  # v - (pi^T M)_j <= 0
    A_eq = np.append(np.ones(m), 0.0)[None, :]
    bounds = [(0, None)] * m + [(None, None)]
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(n), A_eq=A_eq, b_eq=[1.0], bounds=bounds)
    if res.status != 0:
        raise RuntimeError(f"linprog failed: {res.message}")
    return res.x[:m], float(res.x[-1])


def certified_solution(M) -> ZeroSumSolution:
    """Row and column strategies with the duality gap that certifies them (see module doc)."""
    M = _check_matrix(M)
    scale = max(1.0, float(np.abs(M).max()))
    pi, q, value, gap, method = _solve(M)
    if gap <= GAP_TOL * scale:
        return ZeroSumSolution(pi, q, float(value), float(gap), ("simplex", "kernel")[method])
    pi = _normalise(solve_zero_sum_linprog(M)[0])
    q = _normalise(solve_zero_sum_linprog(-M.T)[0])
    lower, upper = _bounds(M, pi, q)
    return ZeroSumSolution(pi, q, float(lower), float(upper - lower), "linprog")


def solve_zero_sum(M) -> tuple[np.ndarray, float]:
    """The maximin mixed strategy of the row player and the game value, certified.

    `M`: (m, n) payoffs to the row player. Returns `(pi, v)`: `pi` (m,) probabilities and
    `v = min_j (pi^T M)_j`, within `GAP_TOL * max(1, max|M|)` of the exact value.
    """
    solution = certified_solution(M)
    return solution.row, solution.value
