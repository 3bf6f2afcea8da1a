"""Mappings that cannot be wrong: the motion itself says whether head, rump and feet fit their roles.

Run by `load_keypoints` on the cleaned track (y up), in this order:

- `undo_lasting_swaps`: a left/right label swap that starts mid-clip and lasts (the tracker, or a
  hand-made mapping of a re-labelled part, exchanges FL and FR from frame N on). At such a frame both
  feet of the pair jump, each to where the other one was heading; the labelling the most frames share
  is kept, the other stretches are swapped back, and a warning names the roles and frames.
- `check_head_rump`: the head leads the motion. Over the ground (taken as the lowest foot, which
  stands, so a panning camera cancels) the body travels toward the head; travel toward the rump
  means head and rump are exchanged (the animal would walk backwards): an error naming the fix.
- `check_roles_move_as_named`: in a gait the feet stand still on the ground part of the time (stance)
  and head and rump never do; a foot that never stands together with a head or rump that stands like
  a foot are exchanged: an error naming both roles and body parts and the mapping to pass.
- `check_fore_hind`: the fore feet lie nearer the head than the hind feet (in the body frame, on
  average over the clip); otherwise fore and hind are exchanged: an error naming the fix.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.ndimage import uniform_filter1d

from vian_jax.motion.keypoints.body import body_angle, body_origin, to_body_frame
from vian_jax.motion.keypoints.clean import Swap
from vian_jax.motion.keypoints.errors import KeypointsError

#: A jump of both feet of a pair larger than this fraction of the body length per frame, that
#: exchanging their labels would shrink below `SWAP_RATIO` of itself, is a label swap.
SWAP_MIN_FRACTION = 0.15
SWAP_RATIO = 0.4
#: Frames over which a lasting swap must hold (longer than the 1-2 frame flickers `fix_pair_swaps` undoes).
SWAP_WINDOW = 4
#: The prediction of a frame reaches back at most this many frames (a short gap, e.g. an occluded
#: far-side foot, is bridged).
SWAP_LOOKBACK = 8
#: Body travel toward the rump in more than this fraction of the frames that move: head and rump swapped.
MAX_BACKWARD_FRACTION = 0.65
#: Fore feet behind the hind feet by more than this fraction of the body length: fore and hind swapped.
FORE_HIND_MARGIN = 0.1
#: A point stands still over the ground in a frame when it moves slower than this fraction of the
#: body's speed over the ground (smoothed over `STILL_WINDOW_S`).
STILL_SPEED = 0.25
STILL_WINDOW_S = 0.05
#: The feet of a gait stand in at least this fraction of the frames (median over the mapped feet; the
#: clips we hold: 0.34-0.69; a backflip 0.11-0.2 is no gait and is not checked).
GAIT_STILL = 0.25
#: A foot standing in fewer frames than this moves like a body point (the head: 0.00); a head or rump
#: standing in more stands like a foot (a foot mapped as the head: 0.51; real heads 0.00-0.13).
FOOT_MIN_STILL = 0.05
BODY_MAX_STILL = 0.3


def _last_present(present: np.ndarray) -> np.ndarray:
    """(T,) index of the last frame <= t where `present` is True; -1 before the first."""
    idx = np.where(present, np.arange(present.shape[0]), -1)
    return np.maximum.accumulate(idx)


def _predicted(x: np.ndarray, t: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity predictions (N, window, 2) of point track `x` (T, 2) at frames t .. t+window-1
    from its last two present frames before each t (gaps skipped), and the lookback (N,): t minus the
    earlier of those frames (a large number where there are not two)."""
    last = _last_present(np.isfinite(x).all(axis=-1))
    p1 = np.where(t >= 1, last[np.maximum(t - 1, 0)], -1)
    p2 = np.where(p1 >= 1, last[np.maximum(p1 - 1, 0)], -1)
    ok = p2 >= 0
    i1, i2 = np.maximum(p1, 0), np.maximum(p2, 0)
    v = (x[i1] - x[i2]) / np.maximum(i1 - i2, 1)[:, None]
    ahead = (t[:, None] + np.arange(window)[None, :] - i1[:, None]).astype(np.float64)
    pred = x[i1][:, None, :] + ahead[..., None] * v[:, None, :]
    return pred, np.where(ok, t - p2, np.iinfo(np.int64).max)


def swap_events(
    xy: np.ndarray, a: int, b: int, min_px: float, ratio: float = SWAP_RATIO, window: int = SWAP_WINDOW
) -> np.ndarray:
    """Frames t where keypoints a and b (T, K, 2) exchange labels for good (not a flicker).

    Each point is predicted at frames t .. t+window-1 at constant velocity from its last two present
    frames before t (a gap of a few frames in between is skipped: `SWAP_LOOKBACK`). Keeping the labels
    must leave both far from the prediction (more than `min_px` together per frame) and exchanging
    them must bring both near (below `ratio` times that), summed over the window's frames where both
    are present: a flicker of 1-2 frames, whose labels come back inside the window, does not count
    (`clean.fix_pair_swaps` undoes those). Of adjacent frames that qualify, the best is kept."""
    T = xy.shape[0]
    t = np.arange(2, T)
    if t.size == 0:
        return np.zeros(0, dtype=np.int64)
    pa, la = _predicted(xy[:, a], t, window)
    pb, lb = _predicted(xy[:, b], t, window)
    frames = np.minimum(t[:, None] + np.arange(window)[None, :], T - 1)
    inside = (t[:, None] + np.arange(window)[None, :]) < T
    oa, ob = xy[frames, a], xy[frames, b]
    both = inside & np.isfinite(oa).all(-1) & np.isfinite(ob).all(-1)
    with np.errstate(invalid="ignore"):
        keep = np.linalg.norm(oa - pa, axis=-1) + np.linalg.norm(ob - pb, axis=-1)
        cross = np.linalg.norm(ob - pa, axis=-1) + np.linalg.norm(oa - pb, axis=-1)
    n = both.sum(axis=1)
    straight = np.where(both, keep, 0.0).sum(axis=1)
    crossed = np.where(both, cross, 0.0).sum(axis=1)
    ok = both[:, 0] & (n >= min(2, window)) & (np.maximum(la, lb) <= SWAP_LOOKBACK)
    score = np.where(ok & (straight > min_px * np.maximum(n, 1)), crossed / np.where(straight > 0, straight, 1.0), np.inf)
    hit = score < ratio
    events = []
    for s, e in _hit_runs(hit):
        events.append(int(t[s + int(np.argmin(score[s:e]))]))
    return np.asarray(events, dtype=np.int64)


def _hit_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the True runs of a 1-D bool array."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def undo_lasting_swaps(
    xy: np.ndarray, pairs: Sequence[tuple[int, int]], min_px: float, roles: Sequence[str]
) -> tuple[np.ndarray, tuple[Swap, ...], tuple[str, ...]]:
    """`xy` with lasting left/right swaps undone (module docstring): (xy, swaps undone, one note per pair)."""
    xy = np.array(xy, dtype=np.float64, copy=True)
    T = xy.shape[0]
    swaps: list[Swap] = []
    notes: list[str] = []
    for a, b in pairs:
        events = swap_events(xy, a, b, min_px)
        if events.size == 0:
            continue
        bounds = [0, *events.tolist(), T]
        parity = np.arange(len(bounds) - 1) % 2
        sizes = np.diff(bounds)
        keep = 0 if sizes[parity == 0].sum() >= sizes[parity == 1].sum() else 1
        undone = []
        for k in np.flatnonzero(parity != keep):
            s, e = bounds[k], bounds[k + 1]
            xy[s:e, a], xy[s:e, b] = xy[s:e, b].copy(), xy[s:e, a].copy()
            undone.append(Swap((roles[a], roles[b]), s, e))
        swaps += undone
        notes.append(lasting_swap_note(undone, T))
    swaps.sort(key=lambda s: (s.start, s.roles))
    return xy, tuple(swaps), tuple(notes)


def lasting_swap_note(swaps: Sequence[Swap], n_frames: int) -> str:
    """The warning for one pair's undone swaps (`Swap`s of the same two roles, in frame order): where the
    labels change, the frames swapped back and how many frames kept their labels; "" for none. Runs of
    at most 2 frames are flickers (`clean.fix_pair_swaps`) and are left out of it, and runs at most 2
    frames apart are one (a flicker inside a lasting swap)."""
    merged: list[Swap] = []
    for s in swaps:  # a flicker inside a lasting swap leaves 1-2 frames between its runs
        if merged and s.start - merged[-1].stop <= 2:
            merged[-1] = Swap(s.roles, merged[-1].start, s.stop)
        else:
            merged.append(s)
    runs = [s for s in merged if s.stop - s.start > 2]
    if not runs:
        return ""
    a, b = runs[0].roles
    at = sorted({f for s in runs for f in (s.start, s.stop) if 0 < f < n_frames})
    kept = n_frames - sum(s.stop - s.start for s in runs)
    return (
        f"{a}/{b} labels exchanged at frame(s) {', '.join(map(str, at))} (both feet jump to where the other was "
        f"heading); swapped back in frames {', '.join(f'[{s.start}:{s.stop}]' for s in runs)} to match the other "
        f"{kept} frames. If those are the wrong ones, exchange mapping.{a} and mapping.{b}, or pick the frames "
        "with frames=START:STOP"
    )


def _lowest_foot_speed(xy: np.ndarray, feet: Sequence[int]) -> np.ndarray:
    """(T-1,) x velocity [px/frame] of the foot lowest above its own floor in each frame (it stands)."""
    y = xy[:, feet, 1]
    floor = np.nanpercentile(y, 10, axis=0)
    h = np.where(np.isfinite(y), y - floor, np.inf)[:-1]
    vx = np.diff(xy[:, feet, 0], axis=0)
    k = np.argmin(h, axis=1)
    v = vx[np.arange(vx.shape[0]), k]
    return np.where(np.isfinite(h).any(axis=1), v, np.nan)


def check_head_rump(xy: np.ndarray, feet: Sequence[int], mapping: Mapping[str, str], source: str) -> None:
    """Raise if the body travels over the ground toward the rump (module docstring)."""
    head, rump = xy[:, 0], xy[:, 1]
    d = head[:, 0] - rump[:, 0]
    if not np.isfinite(d).any() or not feet:
        return
    facing = np.sign(np.nanmedian(d))
    length = float(np.nanmedian(np.linalg.norm(head - rump, axis=-1)))
    travel = np.diff(body_origin(head, rump)[:, 0]) - _lowest_foot_speed(xy, feet)
    moving = np.isfinite(travel) & (np.abs(travel) > 0.002 * length)
    if facing == 0 or moving.sum() < 10:
        return
    backward = float(np.mean(np.sign(travel[moving]) != facing))
    if backward > MAX_BACKWARD_FRACTION:
        raise KeypointsError(
            f"{source}: the body travels toward the rump in {backward:.0%} of the moving frames: head "
            f"({mapping.get('head')}) and rump ({mapping.get('rump')}) look exchanged (the animal would walk "
            f"backwards); swap them: mapping.head={mapping.get('rump')} mapping.rump={mapping.get('head')}"
        )


def still_fractions(xy: np.ndarray, points: Sequence[int], feet: Sequence[int], fps: float) -> dict[int, float]:
    """Point -> the fraction of frames in which it stands still over the ground (`STILL_SPEED`): its x
    velocity against that of the lowest of the other `feet` (which stands on the ground, so a panning
    camera cancels), relative to the body's speed over the ground. `xy` (T, K, 2) y up, ROLES order."""
    n = max(1, int(round(STILL_WINDOW_S * fps)))
    vx = uniform_filter1d(np.nan_to_num(np.diff(xy[..., 0], axis=0)), n, axis=0, mode="nearest")
    y = xy[:-1, :, 1]
    floor = np.full(y.shape[1], np.nan)
    floor[list(feet)] = np.nanpercentile(y[:, list(feet)], 10, axis=0)
    body = 0.5 * (vx[:, 0] + vx[:, 1])
    rows = np.arange(vx.shape[0])
    out = {}
    for k in points:
        others = [f for f in feet if f != k]
        if not others:
            continue
        h = np.where(np.isfinite(y[:, others]), y[:, others] - floor[others], np.inf)
        ground = vx[rows, np.asarray(others)[np.argmin(h, axis=1)]]
        speed = np.nanmedian(np.abs(body - ground))
        if speed > 0:
            out[k] = float(np.mean(np.abs(vx[:, k] - ground) < STILL_SPEED * speed))
    return out


def check_roles_move_as_named(xy: np.ndarray, feet: Sequence[int], mapping: Mapping[str, str], source: str,
                              roles: Sequence[str], fps: float) -> None:
    """Raise if, in a gait (the mapped feet stand still over the ground in at least `GAIT_STILL` of the
    frames), a foot never stands (it moves like a body point) while the head or rump stands like a foot:
    the two are exchanged; names both roles, their body parts and the mapping to pass."""
    if len(feet) < 2:
        return
    still = still_fractions(xy, [0, 1, *feet], feet, fps)
    on_feet = [still[f] for f in feet if f in still]
    if not on_feet or np.median(on_feet) < GAIT_STILL:
        return
    typical = float(np.median(on_feet))
    moving = [f for f in feet if still.get(f, 1.0) < FOOT_MIN_STILL]
    standing = [k for k in (0, 1) if still.get(k, 0.0) > BODY_MAX_STILL]
    if not moving or not standing:
        return  # one alone may be an odd gait; together they are a foot and a body point exchanged
    f, k = moving[0], standing[0]
    raise KeypointsError(
        f"{source}: {roles[f]} ({mapping.get(roles[f])}) never stands still on the ground (in {still[f]:.0%} of the "
        f"frames, the feet in {typical:.0%}): it moves like a body point, not a foot in stance and swing; {roles[k]} "
        f"({mapping.get(roles[k])}) stands still on the ground in {still[k]:.0%} of the frames, as a foot does: they "
        f"look exchanged; swap them: mapping.{roles[k]}={mapping.get(roles[f])} mapping.{roles[f]}={mapping.get(roles[k])}"
    )


def check_fore_hind(xy: np.ndarray, mapped: Sequence[str], mapping: Mapping[str, str], source: str, roles: Sequence[str]) -> None:
    """Raise if the fore feet lie behind the hind feet along the body (module docstring)."""
    head, rump = xy[:, 0], xy[:, 1]
    facing = 1.0 if np.nanmedian(head[:, 0] - rump[:, 0]) >= 0 else -1.0
    m = np.array([facing, 1.0])
    beta, origin = body_angle(head * m, rump * m), body_origin(head * m, rump * m)
    length = float(np.nanmedian(np.linalg.norm(head - rump, axis=-1)))
    fwd = {r: float(np.nanmean(to_body_frame(xy[:, roles.index(r)] * m, origin, beta)[:, 0])) for r in mapped}
    fore = [f for f in ("FR", "FL") if f in fwd]
    hind = [f for f in ("RR", "RL") if f in fwd]
    if not fore or not hind:
        return
    gap = np.mean([fwd[f] for f in fore]) - np.mean([fwd[f] for f in hind])
    if np.isfinite(gap) and gap < -FORE_HIND_MARGIN * length:
        swap = " ".join(
            f"mapping.{f}={mapping[h]} mapping.{h}={mapping[f]}" for f, h in (("FR", "RR"), ("FL", "RL")) if f in mapping and h in mapping
        )
        raise KeypointsError(
            f"{source}: the fore feet ({', '.join(f'{f}={mapping[f]}' for f in fore)}) lie {-gap / length:.2f} body "
            f"lengths behind the hind feet ({', '.join(f'{h}={mapping[h]}' for h in hind)}) along the body: fore and "
            f"hind look exchanged (fore feet lie nearer the head); swap them: {swap}"
        )
