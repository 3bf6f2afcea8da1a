"""A tracker's glitches that no likelihood shows: frozen points and jumps (`find_glitches`).

Both are measured against the animal's own scale, its body length L (the median head-rump distance
in pixels), so that they hold for a mouse at 100 fps as for a horse at 30 fps:

- **Frozen**: a point that does not move (less than `STILL_FRACTION` L from frame to frame) while
  the rest of the animal passes it by more than `FROZEN_TRAVEL` L. A foot planted on the ground also
  stands still, but only while the body passes over it, about half a body length at most (the
  stance length); a point the body leaves behind by a whole body length is not on the animal.
- **Jump**: a point moving faster than `MAX_SPEED` body lengths per second from one frame to the next
  (the fastest clean clip we hold, a dog's canter, reaches 14). A jump that comes back (the point
  returns to where it was within the clip) marks the frames in between; a jump at either end of the
  clip within `max_gap` frames marks the frames to that end.

Their frames become missing before gaps are filled, so short ones are interpolated like any
occlusion and long ones stay gaps; a jump that never comes back cannot be repaired (either side of
it may be the wrong one) and is refused with one line naming the role, the body part, the frame and
the speed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vian_jax.motion.keypoints.errors import KeypointsError

#: Fastest speed of any point of an animal [body lengths per second] (module docstring).
MAX_SPEED = 25.0
#: A point moving less than this [body lengths] from frame to frame stands still.
STILL_FRACTION = 0.002
#: The rest of the animal passes a still point by more than this [body lengths]: it is frozen.
FROZEN_TRAVEL = 1.0
#: A jump and its return cancel when the track ends up within this fraction of the jump.
RETURN_FRACTION = 0.5
#: A glitch is at most this many jumps (out, a few steps, back).
MAX_JUMPS_PAIRED = 6


@dataclass(frozen=True)
class Glitch:
    """Frames [start, stop) (the file's frame numbers) of one role read as missing: kind "frozen" or "jump"."""

    role: str
    """The role and its body part, e.g. "FR (front_right_foot)"."""
    kind: str
    start: int
    stop: int
    detail: str
    """What was measured, e.g. "at (532, 54) px while the body passed it by 5.6 body lengths"."""

    def __str__(self) -> str:
        frames = f"frame {self.start}" if self.stop - self.start == 1 else f"frames {self.start}..{self.stop - 1}"
        return f"{self.role} {self.kind} {frames} ({self.detail})"


def describe(glitches: Sequence[Glitch]) -> str:
    """The glitches in one line, grouped by role and kind: "FR (front_right_foot) jump at frames 0, 15, 30
    (up to 511 px in one frame, 38 body lengths per second; at most 25); ..."."""
    groups: dict[tuple[str, str], list[Glitch]] = {}
    for g in glitches:
        groups.setdefault((g.role, g.kind), []).append(g)
    parts = []
    for (role, kind), gs in groups.items():
        if len(gs) == 1:
            parts.append(str(gs[0]))
            continue
        frames = ", ".join(str(g.start) if g.stop - g.start == 1 else f"{g.start}..{g.stop - 1}" for g in gs)
        worst = gs[0] if kind == "frozen" else max(gs, key=lambda g: float(g.detail.split(" px")[0]))
        parts.append(f"{role} {kind} at frames {frames} ({'largest: ' if kind == 'jump' else ''}{worst.detail})")
    return "; ".join(parts)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def frozen_runs(xy: np.ndarray, k: int, others: Sequence[int], length: float) -> list[tuple[int, int, str]]:
    """(start, stop, what passed it) of the stretches in which point k of `xy` (T, K, 2, y down; ROLES
    order) is frozen (module docstring). What must not pass a still point: for a foot, the body (more
    than `FROZEN_TRAVEL`: a fixed camera) or the ground under the other feet (more than half that: a
    camera that pans, in whose image a planted foot moves with the ground); for head or rump, the other
    of the two (more than half: a body does not stretch). `others`: the other mapped points."""
    x = xy[:, k]
    step = np.linalg.norm(np.diff(x, axis=0), axis=-1)
    still = np.isfinite(step) & (step < STILL_FRACTION * length)
    feet = [o for o in others if o >= 2]
    body = 0.5 * (xy[:, 0] + xy[:, 1])
    ground = _ground_x(xy, feet)[:, None] if k >= 2 and feet else None
    found = []
    for a, b in _runs(still):  # steps a..b-1 are still: frames a..b
        if k >= 2:
            passed = [("the body", _largest_move(body[a : b + 1]) / length, FROZEN_TRAVEL)]
            if ground is not None:
                passed.append(("the ground under the other feet", _largest_move(ground[a : b + 1]) / length, 0.5 * FROZEN_TRAVEL))
        else:
            passed = [("head" if k == 1 else "rump", _largest_move(xy[a : b + 1, 1 - k]) / length, 0.5 * FROZEN_TRAVEL)]
        what, moved, limit = max(passed, key=lambda m: m[1] / m[2])
        if moved > limit:
            found.append((a, b + 1, f"{what} moved {moved:.1f} body lengths past it"))
    return found


def _largest_move(track: np.ndarray) -> float:
    """The largest distance [px] of a (n, 2 or 1) track's present points from its first present one (0 if none)."""
    ok = np.isfinite(track).all(-1)
    if ok.sum() < 2:
        return 0.0
    p = track[ok]
    return float(np.max(np.linalg.norm(p - p[0], axis=-1)))


def _ground_x(xy: np.ndarray, feet: Sequence[int]) -> np.ndarray:
    """(T,) the ground's x in the image up to a constant: the summed x velocity of the lowest of `feet`
    (in image coordinates, y down: the largest y) in each frame, which stands on it."""
    y = xy[:, feet, 1]
    low = np.where(np.isfinite(y), y, -np.inf)[1:]
    vx = np.diff(xy[:, feet, 0], axis=0)
    pick = np.argmax(low, axis=1)
    v = vx[np.arange(vx.shape[0]), pick]
    v = np.where(np.isfinite(v), v, 0.0)
    return np.concatenate([[0.0], np.cumsum(v)])


def jump_stretches(
    x: np.ndarray, bound_px: float, max_gap: int, ignore: np.ndarray | None = None
) -> tuple[list[tuple[int, int, float]], list[tuple[int, float]]]:
    """A point track `x` (T, 2)'s jumps (moves of more than `bound_px` per frame, across gaps per frame
    elapsed; none at the frames `ignore` (T,) marks): ([(start, stop, largest jump [px])] of the
    stretches to read as missing, [(frame, jump [px])] of the jumps that do not come back)."""
    present = np.flatnonzero(np.isfinite(x).all(-1))
    if present.size < 2:
        return [], []
    d = np.diff(x[present], axis=0)
    dt = np.diff(present)
    hit = np.flatnonzero(np.linalg.norm(d, axis=-1) > bound_px * dt)
    if ignore is not None:
        hit = hit[~ignore[present[hit + 1]]]
    frames, jumps = present[hit + 1], d[hit]
    T = x.shape[0]
    # Candidate stretches: events i..j whose jumps add up to (nearly) nothing; the shortest first, each
    # jump used once (spikes every k frames pair as 1-frame stretches, not as the k-1 frames between).
    cands = []
    for i in range(len(hit)):
        total, biggest = np.zeros(2), 0.0
        for j in range(i, min(len(hit), i + MAX_JUMPS_PAIRED)):
            total = total + jumps[j]
            biggest = max(biggest, float(np.linalg.norm(jumps[j])))
            if j > i and np.linalg.norm(total) <= RETURN_FRACTION * biggest:
                cands.append((int(frames[j] - frames[i]), i, j, biggest))
                break
    used = np.zeros(len(hit), dtype=bool)
    stretches = []
    for _, i, j, biggest in sorted(cands):
        if not used[i : j + 1].any():
            used[i : j + 1] = True
            stretches.append((int(frames[i]), int(frames[j]), biggest))
    unpaired = []
    for i in np.flatnonzero(~used):
        if used[i]:
            continue
        px = float(np.linalg.norm(jumps[i]))
        back = _back_at(x, present, int(frames[i]), px, max_gap)
        if back is not None:  # the point returns where it was, by steps too small to count (a flicker between)
            used[i:][frames[i:] < back] = True
            stretches.append((int(frames[i]), back, px))
        elif T - frames[i] <= max_gap and not used[i:].any():
            stretches.append((int(frames[i]), T, px))  # to the clip's end
        elif frames[i] - present[0] <= max_gap and not used[: i + 1].any():
            stretches.append((int(present[0]), int(frames[i]), px))  # from the clip's start
        else:
            unpaired.append((int(frames[i]), px))
    return sorted(stretches), unpaired


def _back_at(x: np.ndarray, present: np.ndarray, t: int, px: float, max_gap: int) -> int | None:
    """The first present frame within `max_gap` frames after a jump of `px` landing at frame t where the
    point is back within `RETURN_FRACTION` of the jump from where it was before it; None if none."""
    before = present[present < t]
    if before.size == 0:
        return None
    start = x[before[-1]]
    for f in present[(present > t) & (present <= t + max_gap)]:
        if np.linalg.norm(x[f] - start) <= RETURN_FRACTION * px:
            return int(f)
    return None


def _exchanged(a: np.ndarray, b: np.ndarray, bound_px: float) -> np.ndarray:
    """(T,) frames where tracks a and b (T, 2) trade places with the frame before (each within
    `bound_px` of where the other was)."""
    out = np.zeros(a.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):
        out[1:] = (np.linalg.norm(a[1:] - b[:-1], axis=-1) < bound_px) & (np.linalg.norm(b[1:] - a[:-1], axis=-1) < bound_px)
    return out


def find_glitches(
    xy: np.ndarray, mapped: np.ndarray, names: Sequence[str], fps: float, first_frame: int, max_gap: int, src: str
) -> tuple[np.ndarray, tuple[Glitch, ...]]:
    """`xy` (T, K, 2, image pixels; NaN missing) with frozen stretches and jumps of the mapped points read
    as missing, and the glitches found (frames numbered from `first_frame`). `names`: each point's
    "role (body part)". KeypointsError for a jump that does not come back (module docstring). Nothing is
    looked for without a head-rump length (points 0 and 1)."""
    xy = np.array(xy, dtype=np.float64, copy=True)
    head_rump = np.linalg.norm(xy[:, 0] - xy[:, 1], axis=-1)
    if not np.isfinite(head_rump).any() or not np.nanmedian(head_rump) > 0:
        return xy, ()
    length = float(np.nanmedian(head_rump))
    bound = MAX_SPEED * length / fps
    points = [k for k in range(xy.shape[1]) if mapped[k]]
    found: list[Glitch] = []
    marks: list[tuple[int, int, int]] = []
    for k in points:
        for a, b, passed in frozen_runs(xy, k, [o for o in points if o != k], length):
            x, y = xy[a, k]
            found.append(Glitch(names[k], "frozen", first_frame + a, first_frame + b, f"still at ({x:.0f}, {y:.0f}) px while {passed}"))
            marks.append((k, a, b))
    for k, a, b in marks:
        xy[a:b, k] = np.nan
    axis_flips = _exchanged(xy[:, 0], xy[:, 1], bound)  # head and rump trade places: `frames` leaves those out
    for k in points:
        stretches, unpaired = jump_stretches(xy[:, k], bound, max_gap, axis_flips if k < 2 else None)
        if unpaired:
            t, px = unpaired[0]
            raise KeypointsError(
                f"{src}: {names[k]} jumps {px:.0f} px at frame {first_frame + t} ({px / length * fps:.0f} body lengths "
                f"per second at {fps:g} fps; an animal moves at most {MAX_SPEED:g}) and does not jump back: the "
                "frames on one side of it are not this body part; pick the frames with frames=START:STOP or check "
                f"the tracking there ({len(unpaired)} such jump(s))"
            )
        for a, b, px in stretches:
            found.append(Glitch(names[k], "jump", first_frame + a, first_frame + b,
                                f"{px:.0f} px in one frame, {px / length * fps:.0f} body lengths per second; at most {MAX_SPEED:g}"))
            xy[a:b, k] = np.nan
    found.sort(key=lambda g: (g.start, g.role))
    return xy, tuple(found)
