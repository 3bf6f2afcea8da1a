"""The part of a clip worth using: ``frames=START:STOP``, or the longest stretch that shows a gait.

Real videos hold more than the motion: the animal walks into view and out of it, stops, turns
around, or the tracker loses it. `parse_frames` reads what a command line gives; `choose_frames`
picks the frames (after cleaning, on the clip's frame grid):

- ``"START:STOP"``: the video's frames START to STOP - 1 (the file's own frame numbers; either end
  may be left out: ``":400"``, ``"190:"``);
- ``"all"``: every frame of the file;
- ``None`` / ``"auto"``: the longest stretch in which (1) the animal is in view: head, rump and at
  least one mapped foot present (likelihood at least the cut-off), losses up to `MAX_BODY_GAP_S`
  bridged (feet lost for a while are filled by the reference from the mean cycle), the stretch
  starting and ending with head and rump present, (2) the body axis
  does not flip: the head-rump line neither turns by more than 90 degrees from one frame to the next
  (head and rump labels exchanged) nor shrinks below `MIN_AXIS_FRACTION` of the body length (the
  animal turns around, seen end-on), and (3) the animal moves steadily one way: its body does not
  travel against the clip's main direction faster than `MAX_BACKWARD_SPEED` body lengths per second
  (smoothed over `SPEED_WINDOW_S`). Every left-out stretch is named with its reason.

Facing either way is fine: a clip of an animal moving right to left is mirrored by `body_frame`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vian_jax.motion.keypoints.errors import KeypointsError

#: A head-rump line shorter than this fraction of the median body length: the animal is end-on.
MIN_AXIS_FRACTION = 0.3
#: Travel against the clip's main direction faster than this [body lengths / s] leaves frames out.
MAX_BACKWARD_SPEED = 0.5
#: Window of the smoothed body speed [s].
SPEED_WINDOW_S = 0.5
#: Head, rump or every foot lost for at most this long [s] still counts as in view (the reference
#: bridges the body's gaps and fills the feet's from the mean cycle).
MAX_BODY_GAP_S = 0.5
#: Left-out stretches named in a report, at most.
MAX_REASONS = 8

_IN_VIEW, _OUT, _FLIP, _BACK = 0, 1, 2, 3


@dataclass(frozen=True)
class FrameChoice:
    """The frames kept: indices [start, stop) of the clip's frame grid, and why."""

    start: int
    stop: int
    how: str
    """"given" (frames=START:STOP), "all" or "auto"."""
    left_out: tuple[str, ...] = ()
    """One line per left-out stretch: video frames and the reason."""


def parse_frames(value: object, where: str = "frames=") -> str | tuple[int | None, int | None] | None:
    """``None`` / ``"auto"`` -> None (automatic), ``"all"`` -> "all", ``"START:STOP"`` or a
    [start, stop] pair -> (start, stop) with None for an open end; anything else is an error."""
    if value is None:
        return None
    if isinstance(value, (list, tuple)) and len(value) == 2:
        value = f"{'' if value[0] is None else value[0]}:{'' if value[1] is None else value[1]}"
    text = str(value).strip()
    if text.lower() in ("auto", "", "none", "null"):
        return None
    if text.lower() == "all":
        return "all"
    a, sep, b = text.partition(":")
    try:
        start = int(a) if a.strip() else None
        stop = int(b) if b.strip() else None
    except ValueError:
        start = stop = -1
    if not sep or (start is not None and start < 0) or (stop is not None and stop < 0):
        raise KeypointsError(
            f"{where}{text!r}: expected START:STOP (video frame numbers, STOP not included, e.g. 190:540), "
            "'auto' (the longest stretch with the animal in view) or 'all'"
        )
    if start is not None and stop is not None and stop <= start:
        raise KeypointsError(f"{where}{text!r}: STOP must be after START")
    return start, stop


def choose_frames(
    xy: np.ndarray,
    mapped: np.ndarray,
    fps: float,
    first_frame: int,
    spec: str | tuple[int | None, int | None] | None,
    source: str,
    role_names: tuple[str, ...],
) -> FrameChoice:
    """The frames to use (see the module docstring) of a cleaned (T, R, 2) track, y up.

    `mapped` (R,) bool marks the roles the mapping gives (the others are built later); roles 0 and
    1 are head and rump. `first_frame` is the video frame of index 0.
    """
    T = xy.shape[0]
    last = first_frame + T
    if spec == "all":
        return FrameChoice(0, T, "all")
    if isinstance(spec, tuple):
        a = first_frame if spec[0] is None else spec[0]
        b = last if spec[1] is None else spec[1]
        if a < first_frame or b > last or b <= a:
            raise KeypointsError(
                f"{source}: frames={spec[0] if spec[0] is not None else ''}:{spec[1] if spec[1] is not None else ''} "
                f"lies outside the file's frames {first_frame}..{last - 1}; expected START:STOP within them"
            )
        i, j = a - first_frame, b - first_frame
        out = [f"frames {first_frame}..{a - 1}: before frames=START"] if i > 0 else []
        out += [f"frames {b}..{last - 1}: after frames=:STOP"] if j < T else []
        return FrameChoice(i, j, "given", tuple(out))
    state = frame_states(xy, mapped, fps)
    ok = state == _IN_VIEW
    runs = _runs(ok)
    if not runs:
        raise KeypointsError(
            f"{source}: no frame shows the animal whole ({_missing_roles(xy, mapped, role_names)} never present "
            "together above the likelihood cut-off); check the mapping or lower likelihood_cutoff"
        )
    a, b = max(runs, key=lambda r: r[1] - r[0])
    body = np.isfinite(xy[a:b, :2]).all(axis=(1, 2))
    if not body.any():
        raise KeypointsError(f"{source}: head and rump are never both present in frames {first_frame + a}..{first_frame + b - 1}")
    a, b = a + int(np.argmax(body)), a + int(body.size - np.argmax(body[::-1]))
    state[:a][state[:a] == _IN_VIEW] = _OUT
    state[b:][state[b:] == _IN_VIEW] = _OUT
    return FrameChoice(a, b, "auto", tuple(_reasons(state, (a, b), first_frame, xy, mapped, role_names)))


def frame_states(xy: np.ndarray, mapped: np.ndarray, fps: float) -> np.ndarray:
    """(T,) per frame: 0 usable, 1 not in view, 2 body axis flips, 3 moving against the clip's direction."""
    T = xy.shape[0]
    bridge = int(round(MAX_BODY_GAP_S * fps))
    body = _bridged(np.isfinite(xy[:, :2]).all(axis=(1, 2)), bridge)
    feet = np.flatnonzero(mapped[2:]) + 2
    a_foot = _bridged(np.isfinite(xy[:, feet]).all(axis=-1).any(axis=1), bridge)
    present = body & a_foot
    state = np.where(present, _IN_VIEW, _OUT)
    if not present.any():
        return state
    d = xy[:, 0] - xy[:, 1]
    length = np.linalg.norm(d, axis=-1)
    body = float(np.nanmedian(length[present]))
    beta = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(np.angle(np.exp(1j * (beta[1:] - beta[:-1]))))
    jump = np.zeros(T, dtype=bool)
    jump[1:] = turn > np.pi / 2
    short = length < MIN_AXIS_FRACTION * body
    state[present & (short | jump)] = _FLIP
    origin_x = 0.5 * (xy[:, 0, 0] + xy[:, 1, 0])
    v = _smoothed_speed(origin_x, present, max(2, int(round(SPEED_WINDOW_S * fps)))) * fps / max(body, 1e-9)
    main = np.sign(np.nanmedian(v[present])) if np.isfinite(v[present]).any() else 0.0
    if main != 0:
        state[(state == _IN_VIEW) & (v * main < -MAX_BACKWARD_SPEED)] = _BACK
    return state


def _bridged(mask: np.ndarray, max_gap: int) -> np.ndarray:
    """`mask` with interior runs of at most `max_gap` False frames set True."""
    out = mask.copy()
    for a, b in _runs(~mask):
        if a > 0 and b < mask.size and b - a <= max_gap:
            out[a:b] = True
    return out


def _smoothed_speed(x: np.ndarray, present: np.ndarray, w: int) -> np.ndarray:
    """(T,) dx/dt [per frame] over a centred window of `w` frames (NaN where either end is missing)."""
    T = x.size
    h = w // 2
    v = np.full(T, np.nan)
    lo = np.clip(np.arange(T) - h, 0, T - 1)
    hi = np.clip(np.arange(T) + h, 0, T - 1)
    good = present[lo] & present[hi] & (hi > lo)
    v[good] = (x[hi[good]] - x[lo[good]]) / (hi[good] - lo[good])
    return v


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _missing_roles(xy: np.ndarray, mapped: np.ndarray, role_names: tuple[str, ...], sl: slice = slice(None)) -> str:
    """The mapped roles missing most in `sl`, as 'head, FL'."""
    miss = ~np.isfinite(xy[sl]).all(axis=-1)
    frac = {role_names[k]: float(miss[:, k].mean()) for k in np.flatnonzero(mapped)}
    worst = max(frac.values(), default=0.0)
    return ", ".join(r for r, f in frac.items() if f >= 0.5 * worst and f > 0) or "a role"


def _reasons(
    state: np.ndarray, kept: tuple[int, int], first: int, xy: np.ndarray, mapped: np.ndarray, role_names: tuple[str, ...]
) -> list[str]:
    """One line per left-out stretch (consecutive frames of one state, or a shorter usable stretch)."""
    out: list[str] = []
    T = state.size
    t = 0
    while t < T:
        if kept[0] <= t < kept[1]:
            t = kept[1]
            continue
        s = state[t]
        u = t + 1
        while u < T and state[u] == s and not (kept[0] <= u < kept[1]):
            u += 1
        what = {
            _IN_VIEW: "a shorter stretch in view",
            _OUT: f"not in view ({_missing_roles(xy, mapped, role_names, slice(t, u))} missing or below the likelihood cut-off)",
            _FLIP: "the body axis flips (head-rump line reversed or end-on)",
            _BACK: "moving against the clip's direction",
        }[int(s)]
        out.append(f"frames {first + t}..{first + u - 1}: {what}")
        t = u
    if len(out) > MAX_REASONS:
        out = out[: MAX_REASONS - 1] + [f"... and {len(out) - MAX_REASONS + 1} more stretches"]
    return out
