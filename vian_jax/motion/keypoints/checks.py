"""Mappings that cannot be wrong: the motion itself says whether head, rump and feet fit their roles.

Run by `load_keypoints` on the cleaned track (y up), in this order:

- `undo_lasting_swaps`: a left/right label swap that starts mid-clip and lasts (the tracker, or a
  hand-made mapping of a re-labelled part, exchanges FL and FR from frame N on). At such a frame both
  feet of the pair jump, each to where the other one was heading; the labelling the most frames share
  is kept, the other stretches are swapped back, and a warning names the roles and frames.
- `check_head_rump`: the head leads the motion. Over the ground (taken as the lowest foot, which
  stands, so a panning camera cancels) the body travels toward the head; travel toward the rump
  means head and rump are exchanged (the animal would walk backwards): an error naming the fix.
- `check_fore_hind`: the fore feet lie nearer the head than the hind feet (in the body frame, on
  average over the clip); otherwise fore and hind are exchanged: an error naming the fix.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from vian_jax.motion.keypoints.body import body_angle, body_origin, to_body_frame
from vian_jax.motion.keypoints.clean import Swap
from vian_jax.motion.keypoints.errors import KeypointsError

#: A jump of both feet of a pair larger than this fraction of the body length per frame, that
#: exchanging their labels would shrink below `SWAP_RATIO` of itself, is a label swap.
SWAP_MIN_FRACTION = 0.15
SWAP_RATIO = 0.4
#: Body travel toward the rump in more than this fraction of the frames that move: head and rump swapped.
MAX_BACKWARD_FRACTION = 0.65
#: Fore feet behind the hind feet by more than this fraction of the body length: fore and hind swapped.
FORE_HIND_MARGIN = 0.1


def swap_events(xy: np.ndarray, a: int, b: int, min_px: float, ratio: float = SWAP_RATIO) -> np.ndarray:
    """Frames t where keypoints a and b (T, K, 2) exchange labels: from the constant-velocity
    prediction of frames t-2, t-1, keeping the labels moves both far (more than `min_px` together)
    and exchanging them would bring both near (below `ratio` times that)."""
    p = 2.0 * xy[1:-1] - xy[:-2]  # prediction of frames 2..T-1
    now = xy[2:]
    straight = np.linalg.norm(now[:, a] - p[:, a], axis=-1) + np.linalg.norm(now[:, b] - p[:, b], axis=-1)
    crossed = np.linalg.norm(now[:, b] - p[:, a], axis=-1) + np.linalg.norm(now[:, a] - p[:, b], axis=-1)
    hit = np.isfinite(straight) & np.isfinite(crossed) & (straight > min_px) & (crossed < ratio * straight)
    return np.flatnonzero(hit) + 2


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
            swaps.append(Swap((roles[a], roles[b]), s, e))
            undone.append(f"[{s}:{e}]")
        notes.append(
            f"{roles[a]}/{roles[b]} labels exchanged at frame(s) {', '.join(map(str, events.tolist()))} (both feet "
            f"jump to where the other was heading); swapped back in frames {', '.join(undone)} to match the "
            f"other {int(sizes[parity == keep].sum())} frames. If those are the wrong ones, exchange mapping.{roles[a]} "
            f"and mapping.{roles[b]}, or pick the frames with frames=START:STOP"
        )
    swaps.sort(key=lambda s: (s.start, s.roles))
    return xy, tuple(swaps), tuple(notes)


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
