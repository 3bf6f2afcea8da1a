"""fix_pair_swaps against its earlier whole-clip rescan (the behaviour it must keep while running in O(T log T))."""

from __future__ import annotations

import numpy as np
import pytest

from vian_jax.motion.keypoints.clean import fix_pair_swaps, Swap


def _fix_pair_swaps_rescan(xy, pairs, min_px, max_len=2, ratio=0.5, roles=None):
    """The earlier implementation: score every candidate run, undo the best, rescan the whole clip."""
    xy = np.array(xy, dtype=np.float64, copy=True)
    T = xy.shape[0]
    names = list(roles) if roles is not None else [str(k) for k in range(xy.shape[1])]
    found = []

    def best(a, b, done):
        top = None
        for L in range(1, max_len + 1):
            for t in range(1, T - L):
                lo, hi = t - 1, t + L
                if done[t:hi].any():
                    continue
                ends = xy[[lo, hi]][:, [a, b]]
                seg = xy[t:hi][:, [a, b]]
                if not (np.isfinite(ends).all() and np.isfinite(seg).all()):
                    continue
                w = (np.arange(t, hi) - lo) / (hi - lo)
                pred = (1.0 - w)[:, None, None] * ends[0] + w[:, None, None] * ends[1]
                keep = np.linalg.norm(seg - pred, axis=-1).sum()
                swap = np.linalg.norm(seg[:, ::-1] - pred, axis=-1).sum()
                if keep > min_px * L and swap < ratio * keep and (top is None or keep - swap > top[0]):
                    top = (keep - swap, t, hi)
        return top

    for a, b in pairs:
        done = np.zeros(T, dtype=bool)
        while (cand := best(a, b, done)) is not None:
            _, t, hi = cand
            xy[t:hi, a], xy[t:hi, b] = xy[t:hi, b].copy(), xy[t:hi, a].copy()
            done[t:hi] = True
            found.append(Swap((names[a], names[b]), t, hi))
    found.sort(key=lambda s: (s.start, s.roles))
    return xy, tuple(found)


def _walk_with_swaps(T: int, seed: int) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """Four feet swinging back and forth (two left/right pairs), noise, missing points and label swaps
    of 1-3 frames, some of them next to each other or to a missing point."""
    rng = np.random.default_rng(seed)
    t = np.arange(T, dtype=float)
    xy = np.zeros((T, 4, 2))
    for k in range(4):
        ph = 2 * np.pi * t / 23.0 + k * np.pi / 2
        xy[:, k, 0] = 200 + 60 * np.sin(ph) + 4 * t + 30 * (k % 2)
        xy[:, k, 1] = 400 - 25 * np.maximum(np.sin(ph), 0) - 40 * (k // 2)
    xy += rng.normal(0, 1.5, xy.shape)
    swaps = []
    for start in rng.choice(np.arange(2, T - 5), T // 12, replace=False):
        a, b = ((0, 1), (2, 3))[int(rng.integers(2))]
        L = int(rng.integers(1, 4))
        xy[start : start + L, [a, b]] = xy[start : start + L, [b, a]]
        swaps.append((int(start), L, a))
    xy[rng.choice(T, T // 40, replace=False), int(rng.integers(4))] = np.nan
    return xy, swaps


@pytest.mark.parametrize("seed, max_len, ratio", [(0, 2, 0.5), (1, 2, 0.5), (2, 3, 0.7), (3, 1, 0.5)])
def test_fix_pair_swaps_equals_the_whole_clip_rescan(seed, max_len, ratio):
    xy, planted = _walk_with_swaps(300, seed)
    kw = dict(pairs=[(0, 1), (2, 3)], min_px=5.0, max_len=max_len, ratio=ratio, roles=["FR", "FL", "RR", "RL"])
    out, swaps = fix_pair_swaps(xy, **kw)
    ref_out, ref_swaps = _fix_pair_swaps_rescan(xy, **kw)
    assert len(swaps) >= 10, "the case should undo several swaps"
    assert swaps == ref_swaps
    np.testing.assert_array_equal(out, ref_out)

