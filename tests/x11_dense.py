"""X-11's linear steps as dense n x n matrices, written from the rules alone, for tests only.

An oracle of its own for the banded operators of ``vian_jax.motion.x11``: it imports nothing from
the package and builds every filter another way than the code it checks. The section numbers are
those of docs/x11.md; the 3x9 and 3x15 end rows are X-13's tables (``endsf.f``) as written there.

* Henderson weights (spec section 4.1) come from Henderson's definition, not the closed form: the
  weights of odd length N whose third differences have the least sum of squares (the weights taken
  as zero outside the filter) among those that keep every quadratic. Solved exactly in rational
  arithmetic; the problem is symmetric, so the weights keep cubics too.
* Musgrave end weights (spec section 4.2) come from the least-squares problem that the spec's
  formula is the solution of: M weights as close as possible to the first M symmetric ones, with
  the same sum, and a penalty R on how differently they follow a straight line than the symmetric
  filter does, ``sum_i (u_i - c_i)^2 + R (sum_i i u_i - sum_j j c_j)^2``. Also solved exactly.
* The centred MA and the central seasonal weights are products of simple moving averages
  (a 2xP MA is a 2-term average of P-term averages, a 3x5 one a 3-term average of 5-term
  averages); the seasonal end rows are the spec's formulas and tables as written there.
* SeasFilt is the operator product R (I - E M) F: the column filters F scattered through selection
  matrices, the MA M on the range, the end-fill selection E of section 3.3, R the range.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from fractions import Fraction

import numpy as np

#: pi as X-13 writes it in R = 4 / (pi IC^2) (section 4.2).
PI = Fraction("3.14159265358979")


# ------------------------------------------------------------------------------------------------
# Exact linear algebra
# ------------------------------------------------------------------------------------------------
def _solve(a: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """x with a x = b for a square nonsingular a (Gauss-Jordan in Fractions: no round-off)."""
    size = len(b)
    rows = [list(r) + [v] for r, v in zip(a, b)]
    for col in range(size):
        pivot = next(r for r in range(col, size) if rows[r][col] != 0)
        rows[col], rows[pivot] = rows[pivot], rows[col]
        inv = 1 / rows[col][col]
        rows[col] = [v * inv for v in rows[col]]
        for r in range(size):
            f = rows[r][col]
            if r != col and f != 0:
                rows[r] = [v - f * p for v, p in zip(rows[r], rows[col])]
    return [r[-1] for r in rows]


def _kkt(q: list[list[Fraction]], g: list[Fraction], a: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """argmin_x x'Qx/2 - g'x subject to A x = b (Q positive definite on the constraint set)."""
    n, m = len(g), len(b)
    zero = Fraction(0)
    big = [q[i] + [a[k][i] for k in range(m)] for i in range(n)] + [a[k] + [zero] * m for k in range(m)]
    return _solve(big, list(g) + list(b))[:n]


# ------------------------------------------------------------------------------------------------
# Henderson and Musgrave (spec sections 4.1, 4.2)
# ------------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def henderson_exact(length: int) -> tuple[Fraction, ...]:
    """Henderson weights w_{-a..a}, a = (N-1)/2, as Fractions: least sum of squared third differences
    (zero outside [-a, a]) among the weights that keep constants, lines and parabolas.

    The problem is strictly convex and unchanged by reversing time, so its one solution is symmetric:
    it is solved over the a + 1 weights w_0..w_a (w_{-j} = w_j), where lines are kept by symmetry.
    """
    if length < 3 or length % 2 == 0:
        raise ValueError(f"henderson_exact: length must be an odd integer >= 3, got {length!r}")
    a = length // 2
    # Third differences of the weights padded with three zeros each side (N + 3 of them), in terms
    # of the free weights: row r is w[r-3] ... w[r] with -1, 3, -3, 1, and w at lag j is v[|j|].
    diff = []
    for r in range(length + 3):
        row = [Fraction(0)] * (a + 1)
        for step, coef in enumerate((-1, 3, -3, 1)):
            lag = r + step - 3 - a
            if -a <= lag <= a:
                row[abs(lag)] += coef
        diff.append(row)
    q = [[sum(d[i] * d[j] for d in diff) for j in range(a + 1)] for i in range(a + 1)]
    total = [Fraction(1)] + [Fraction(2)] * a  # sum of the weights
    second = [Fraction(2 * j * j) for j in range(a + 1)]  # sum of j^2 w_j
    v = _kkt(q, [Fraction(0)] * (a + 1), [total, second], [Fraction(1), Fraction(0)])
    return tuple(v[abs(j)] for j in range(-a, a + 1))


def henderson_weights(length: int) -> np.ndarray:
    """Symmetric Henderson weights of odd length N >= 3 (float64, correctly rounded)."""
    return np.array([float(w) for w in henderson_exact(length)])


@functools.lru_cache(maxsize=None)
def _musgrave_exact(length: int, available: int, ic: float) -> tuple[Fraction, ...]:
    c = henderson_exact(length)
    return musgrave_exact(c, available, ic)


def musgrave_exact(symmetric: Sequence[Fraction], available: int, ic: float) -> tuple[Fraction, ...]:
    """Musgrave end weights u_1..u_M for the symmetric filter c_1..c_K: the minimiser of
    sum_i (u_i - c_i)^2 + R (sum_i i u_i - sum_j j c_j)^2 with sum_i u_i = sum_j c_j, R = 4 / (pi IC^2)."""
    c = [Fraction(v) for v in symmetric]
    k, m = len(c), int(available)
    if k % 2 == 0 or not (k + 1) // 2 <= m <= k - 1:
        raise ValueError(f"musgrave_exact: need odd K and (K+1)/2 <= M <= K-1, got K={k}, M={m}")
    r = 4 / (PI * Fraction(ic) ** 2)
    line = sum(j * cj for j, cj in enumerate(c, start=1))  # the symmetric filter's response to t -> t
    idx = range(1, m + 1)
    q = [[(i == j) + r * i * j for j in idx] for i in idx]
    g = [c[i - 1] + r * i * line for i in idx]
    return tuple(_kkt(q, g, [[Fraction(1)] * m], [sum(c)]))


def musgrave_weights(symmetric_length: int, available: int, ic: float) -> np.ndarray:
    """Musgrave end weights (float64) of the Henderson filter of ``symmetric_length`` terms, M = ``available``."""
    return np.array([float(u) for u in _musgrave_exact(symmetric_length, available, float(ic))])


def henderson_matrix(n: int, length: int, tic: float, true7term: bool) -> np.ndarray:
    """n x n Henderson trend with Musgrave end weights (spec sections 5.1, 5.2)."""
    mat = np.zeros((n, n))

    def symmetric(rows, size):
        w, half = henderson_weights(size), size // 2
        for t in rows:
            mat[t, t - half : t + half + 1] = w

    if length == 7 and not true7term:  # the 7-term rule: H5 next to the ends, H5 ends with Tic 0.001
        symmetric(range(3, n - 3), 7)
        symmetric((2, n - 3), 5)
        k, ic = 5, 0.001
    else:
        symmetric(range(length // 2, n - length // 2), length)
        k, ic = length, tic
    for i in range(1, (k - 1) // 2 + 1):  # the point n - i and, mirrored, the point i - 1
        m = (k + 1) // 2 + i - 1
        u = musgrave_weights(k, m, ic)
        mat[n - i, n - m :] = u
        mat[i - 1, m - 1 :: -1] = u
    return mat


# ------------------------------------------------------------------------------------------------
# Moving averages (spec section 2)
# ------------------------------------------------------------------------------------------------
def _average(n: int, first: int, width: int) -> np.ndarray:
    """n x n: row t is the mean of x[t + first .. t + first + width - 1] where that lies in [0, n-1], else 0."""
    mat = np.zeros((n, n))
    for t in range(n):
        if 0 <= t + first and t + first + width <= n:
            mat[t, t + first : t + first + width] = 1.0 / width
    return mat


def _rows_only(mat: np.ndarray, lo: int, hi: int) -> np.ndarray:
    out = np.zeros_like(mat)
    out[lo : hi + 1] = mat[lo : hi + 1]
    return out


def ma_matrix(n: int, period: int) -> np.ndarray:
    """The centred MA M_P as an n x n matrix, rows outside [h, n-1-h] zero (no end weights)."""
    h = period // 2
    if period % 2:
        ma = _average(n, -h, period)
    else:  # 2xP: the mean of the P-term averages starting at t - h and at t - h + 1
        ma = _average(n, 0, 2) @ _average(n, -h, period)
    return _rows_only(ma, h, n - 1 - h)


# ------------------------------------------------------------------------------------------------
# Column filters (spec section 3.1)
# ------------------------------------------------------------------------------------------------
#: End rows as the spec writes them: {1-based position in the column: weight}, divisor; S1, S2, ...
_END_FORMULAS = {
    "s3x1": [({1: 0.61, 2: 0.39}, 1.0)],
    "s3x3": [({1: 11, 2: 11, 3: 5}, 27.0), ({1: 0.7, 2: 1, 3: 0.7, 4: 0.3}, 2.7)],
    "s3x5": [({1: 17, 2: 17, 3: 17, 4: 9}, 60.0), ({1: 15, 2: 15, 3: 15, 4: 11, 5: 4}, 60.0),
             ({1: 9, 2: 13, 3: 13, 4: 13, 5: 8, 6: 4}, 60.0)],
}
#: s3x9 end rows 1..5 (spec section 3.1), renormalised when used.
_S3X9_TABLE = """
    .246 .221 .197 .173 .112 .051
    .208 .192 .176 .160 .144 .092 .028
    .173 .163 .154 .143 .133 .123 .079 .032
    .141 .137 .132 .128 .123 .117 .113 .075 .034
    .084 .120 .118 .117 .116 .114 .113 .111 .073 .034
"""


def _s3x9_rows() -> list[list[float]]:
    return [[float(v) for v in line.split()] for line in _S3X9_TABLE.strip().splitlines()]


def _s3x15_rows() -> list[list[float]]:
    """Rows 1..8: 'a x5, .06667 x (jj+1), .04444, last' for jj = 1..7, then row 8 (spec section 3.1)."""
    a = ".16 .14667 .13333 .12 .10667 .09333 .08".split()
    last = ".02222 .02220 .02223 .02221 .02219 .02222 .02220".split()
    rows = [[float(a[jj - 1])] * 5 + [0.06667] * (jj + 1) + [0.04444, float(last[jj - 1])] for jj in range(1, 8)]
    return rows + [[0.04889] + [0.07111] * 4 + [0.06667] * 9 + [0.04444, 0.02220]]


#: The 3xm filters: m, and how many values a central row reaches on each side ((m + 1) / 2).
_THREE_BY = {"s3x1": 1, "s3x3": 3, "s3x5": 5, "s3x9": 9, "s3x15": 15}


def column_filter(k: int, name: str) -> np.ndarray:
    """k x k filter of one column s_1..s_k (row i gives S_i), for a filter name of stage use."""
    mean = np.full((k, k), 1.0 / k)
    if name == "stable" or (name == "s3x15" and k < 20):
        return mean
    if name not in _THREE_BY:
        raise ValueError(f"column_filter: unknown filter {name!r}")
    m = _THREE_BY[name]
    reach = (m + 1) // 2
    if k < {"s3x1": 2, "s3x3": 3, "s3x5": 4}.get(name, 1):
        raise ValueError(f"column_filter: the spec gives no {name} rows for a column of {k} values")
    # Central rows: a 3-term average of m-term averages (rows that reach past the column are cut below).
    w = _rows_only(_average(k, -1, 3) @ _average(k, -(m // 2), m), reach, k - 1 - reach)
    if name in _END_FORMULAS:
        for row, (coefs, div) in enumerate(_END_FORMULAS[name]):
            if max(coefs) > k:  # the column is too short for this row: the special cases below
                continue
            w[row] = 0.0
            w[k - 1 - row] = 0.0
            for pos, c in coefs.items():
                w[row, pos - 1] = c / div
                w[k - 1 - row, k - pos] = c / div
        if name == "s3x3" and k == 3:
            w[1] = 1.0 / 3.0  # S2 = (s1 + s2 + s3) / 3
        if name == "s3x5" and k == 4:
            w[1] = w[2] = 0.25  # S2 = S3 = mean(s1..s4)
        if name == "s3x5" and k == 5:
            w[2] = 0.2  # S3 = mean(s1..s5)
        return w
    rows = _s3x9_rows() if name == "s3x9" else _s3x15_rows()
    for jj, row in enumerate(rows, start=1):  # row jj uses the first jj + reach values
        first, mirror = jj - 1, k - jj
        if first > mirror:
            break
        if len(row) > k:
            w[first] = w[mirror] = 1.0 / k
            continue
        u = np.array(row) / sum(row)
        w[first] = 0.0
        w[mirror] = 0.0
        w[first, : u.size] = u
        w[mirror, k - u.size :] = u[::-1]
    return w


# ------------------------------------------------------------------------------------------------
# SeasFilt and the stage-1 extension (spec sections 3.2-3.4)
# ------------------------------------------------------------------------------------------------
def requested_filters(n: int, period: int, seasonal: str | Sequence[str], start: int) -> list[str]:
    """One filter name per calendar period as the spec reads them: s3x15 is stable under 20 years."""
    names = [seasonal] * period if isinstance(seasonal, str) else list(seasonal)
    if math.ceil((start + n - 1) / period) < 20:
        names = ["stable" if s == "s3x15" else s for s in names]
    return names


def stage_filter(name: str, stage: int, msr_choice: str | None) -> str:
    """Spec section 3.2: x11default and msr are 3x3 then 3x5 (msr: its MSR choice in D10); others both stages."""
    if name in ("x11default", "msr"):
        if stage == 1:
            return "s3x3"
        return msr_choice if name == "msr" and msr_choice is not None else "s3x5"
    return name


def seasfilt_matrix(n: int, period: int, seasonal: str | Sequence[str], lo: int, hi: int, stage: int, *,
                    start: int = 1, msr_choice: str | None = None) -> np.ndarray:
    """n x n matrix of SeasFilt(X; [lo, hi]; stage) for the requested filters ``seasonal`` (one name or P):
    the column filters, then minus their centred MA, whose missing ends are filled as in section 3.3."""
    p, h = period, period // 2
    names = requested_filters(n, period, seasonal, start)

    def calendar(t: int) -> int:  # 0-based period of sample t
        return (t + start - 1) % p

    short = hi - lo + 1 < 5 * p
    filt = np.zeros((n, n))
    for first in range(lo, lo + p):
        pick = np.eye(n)[first : hi + 1 : p]  # k x n: selects the column's values
        name = "stable" if short else stage_filter(names[calendar(first)], stage, msr_choice)
        filt += pick.T @ column_filter(pick.shape[0], name) @ pick
    centre = _rows_only(ma_matrix(n, p), lo + h, hi - h)
    fill = np.zeros((n, n))  # row t selects where T[t] is read from
    for t in range(lo + h, hi - h + 1):
        fill[t, t] = 1.0
    for i in range(1, h + 1):
        t = lo + h - i
        fill[t, t + p if names[calendar(t)] == "stable" else lo + h] = 1.0
        t = hi - h + i
        fill[t, t - p if names[calendar(t)] == "stable" else hi - h] = 1.0
    keep = np.diag(((np.arange(n) >= lo) & (np.arange(n) <= hi)).astype(float))
    return keep @ (np.eye(n) - fill @ centre) @ filt


def extend_matrix(n: int, period: int) -> np.ndarray:
    """n x n copy of spec section 3.4: the h values at each end take the same period's value one year
    inwards (those values are inside [h, n-1-h] themselves, so the order of the copies does not matter)."""
    h = period // 2
    source = np.arange(n)
    source[n - h :] -= period
    source[:h] += period
    return np.eye(n)[source]
