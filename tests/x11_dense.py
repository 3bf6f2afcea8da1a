"""Dense n x n reference operators of vian_jax.motion.x11 (spec sections 2, 3, 4), for tests only.

These are the matrices X-11's linear steps were once built from: each row written out from the
spec, with no banded structure assumed. ``vian_jax.motion.x11`` applies the same operators as
convolutions and fixed end blocks; the tests compare the two at sizes where n x n still fits.
"""

from __future__ import annotations

import numpy as np

from vian_jax.motion import x11


def ma_matrix(cfg: x11.X11Config) -> np.ndarray:
    """n x n centred MA M_P; rows outside Omega1 = [h, n-1-h] are zero (spec section 2)."""
    n, h = cfg.n, cfg.h
    w = x11.centred_ma_weights(cfg.period)
    mat = np.zeros((n, n))
    for t in range(h, n - h):
        mat[t, t - h : t + h + 1] = w
    return mat


def seasfilt_matrix(cfg: x11.X11Config, lo: int, hi: int, stage: int, msr_choice: str | None = None) -> np.ndarray:
    """n x n matrix of SeasFilt(X; [lo, hi]; stage): column filters then centring (spec section 3)."""
    n, p, h = cfg.n, cfg.period, cfg.h
    names = [x11._stage_filter(s, stage, msr_choice) for s in cfg.seasonal]
    short = hi - lo + 1 < 5 * p
    filt = np.zeros((n, n))
    for j in range(lo, lo + p):
        idx = np.arange(j, hi + 1, p)
        name = "stable" if short else names[x11._period_of(cfg, j)]
        filt[np.ix_(idx, idx)] = x11.seasonal_column_matrix(idx.size, name)
    stable_fill = [s == "stable" for s in cfg.seasonal]
    ma = np.zeros((n, n))
    w = x11.centred_ma_weights(p)
    for t in range(lo + h, hi - h + 1):
        ma[t, t - h : t + h + 1] = w
    for i in range(1, h + 1):
        t = lo + h - i
        ma[t] = ma[t + p] if stable_fill[x11._period_of(cfg, t)] else ma[lo + h]
        t = hi - h + i
        ma[t] = ma[t - p] if stable_fill[x11._period_of(cfg, t)] else ma[hi - h]
    ident = np.zeros((n, n))
    ident[lo : hi + 1, lo : hi + 1] = np.eye(hi - lo + 1)
    return (ident - ma) @ filt


def extend_matrix(cfg: x11.X11Config) -> np.ndarray:
    """n x n copy matrix of spec section 3.4: Omega1 values kept, ends copied one period inwards."""
    n, p, h = cfg.n, cfg.period, cfg.h
    src = np.arange(n)
    for t in range(n - h, n):
        src[t] = src[t - p]
    for t in range(h - 1, -1, -1):
        src[t] = src[t + p]
    mat = np.zeros((n, n))
    mat[np.arange(n), src] = 1.0
    return mat


def henderson_matrix(n: int, length: int, tic: float, true7term: bool) -> np.ndarray:
    """n x n Henderson trend with Musgrave end weights (spec sections 4, 5.1, 5.2)."""
    mat = np.zeros((n, n))
    if length == 7 and not true7term:
        sym7, sym5 = x11.henderson_weights(7), x11.henderson_weights(5)
        for t in range(3, n - 3):
            mat[t, t - 3 : t + 4] = sym7
        for t in (2, n - 3):
            mat[t, t - 2 : t + 3] = sym5
        ends_from, k, ic = sym5, 5, 0.001
    else:
        sym = x11.henderson_weights(length)
        half = length // 2
        for t in range(half, n - half):
            mat[t, t - half : t + half + 1] = sym
        ends_from, k, ic = sym, length, tic
    for i in range(1, (k - 1) // 2 + 1):
        m = (k + 1) // 2 + i - 1
        u = x11.musgrave_weights(ends_from, m, ic)
        mat[n - i, n - m :] = u
        mat[i - 1, :m] = u[::-1]
    return mat
