"""The animal's body frame in the image (paper step 2, equations for beta and x_body, y_body).

beta = atan2(y_head - y_rump, x_head - x_rump) is the body's angle in the image (y up). The feet are
taken relative to the body origin, the midpoint of head and rump, and rotated by -beta:

    x_body = x cos(beta) + y sin(beta)
    y_body = y cos(beta) - x sin(beta)

so x_body is the foot's forward coordinate along the head-rump line and y_body its height across it
(negative: below the body). The paper's arctan of a ratio is read as atan2 so that the angle keeps its
quadrant (a backflip turns through all four).

Facing: an animal walking to the left has its head at smaller x than its rump. `body_frame` finds the
direction from the median of x_head - x_rump over the clip and, for a left-facing animal, mirrors x
(x -> -x) before anything else, so that forward is always +x and beta is near 0 for a level body.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vian_jax.motion.keypoints.errors import KeypointsError

if TYPE_CHECKING:
    from vian_jax.motion.keypoints.core import Keypoints


def body_angle(head_xy: np.ndarray, rump_xy: np.ndarray) -> np.ndarray:
    """beta = atan2(y_head - y_rump, x_head - x_rump) [rad], y up; broadcasts over leading axes."""
    head_xy = np.asarray(head_xy, dtype=np.float64)
    rump_xy = np.asarray(rump_xy, dtype=np.float64)
    d = head_xy - rump_xy
    return np.arctan2(d[..., 1], d[..., 0])


def body_origin(head_xy: np.ndarray, rump_xy: np.ndarray) -> np.ndarray:
    """The body origin: the midpoint of head and rump."""
    return 0.5 * (np.asarray(head_xy, dtype=np.float64) + np.asarray(rump_xy, dtype=np.float64))


def to_body_frame(points: np.ndarray, origin: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Points relative to `origin`, rotated by -beta (paper eq.): x_b = x cos b + y sin b,
    y_b = y cos b - x sin b, with (x, y) = point - origin.

    Args:
        points: (..., 2).
        origin: broadcastable to `points`.
        beta: broadcastable to points[..., 0].
    """
    p = np.asarray(points, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)
    c, s = np.cos(b), np.sin(b)
    x, y = p[..., 0], p[..., 1]
    return np.stack([x * c + y * s, y * c - x * s], axis=-1)


def facing_direction(head_xy: np.ndarray, rump_xy: np.ndarray) -> int:
    """+1 if the animal faces +x (head right of rump over most of the clip), -1 if it faces -x."""
    dx = np.asarray(head_xy, dtype=np.float64)[..., 0] - np.asarray(rump_xy, dtype=np.float64)[..., 0]
    med = np.nanmedian(dx) if np.isfinite(dx).any() else np.nan
    if not np.isfinite(med) or med == 0.0:
        raise KeypointsError("cannot tell which way the animal faces: head and rump never apart in x")
    return 1 if med > 0 else -1


def unwrap_angle(beta: np.ndarray) -> np.ndarray:
    """np.unwrap over the finite samples (NaN stays NaN), so that a full turn reads 0 -> 2 pi."""
    beta = np.array(beta, dtype=np.float64, copy=True)
    ok = np.isfinite(beta)
    if ok.any():
        beta[ok] = np.unwrap(beta[ok])
    return beta


@dataclass(frozen=True)
class BodyTrack:
    """Feet in the animal's body frame over time (pixels), forward = +x whatever the facing."""

    beta: np.ndarray
    """(T,) body angle [rad], head over rump positive, unwrapped (continuous through full turns)."""
    feet: np.ndarray
    """(T, 4, 2) per foot (FR, FL, RR, RL): forward coordinate x_body and height y_body [px]
    relative to the body origin (height is negative below the body)."""
    body_length: float
    """Median head-rump distance [px]."""
    fps: float
    t: np.ndarray
    """(T,) time [s]."""
    origin: np.ndarray
    """(T, 2) body origin in the (mirrored when facing left) image, y up [px]."""
    facing: int
    """+1: the animal faced +x in the image; -1: it faced -x and x was mirrored."""
    source: str = ""
    inferred: tuple[str, ...] = ()
    """Far-side feet built from their near-side partners (`Keypoints.inferred`), e.g. ("FL", "RL")."""

    @property
    def feet_normalized(self) -> np.ndarray:
        """`feet` in body lengths."""
        return self.feet / self.body_length


def body_frame(kp: Keypoints) -> BodyTrack:
    """The paper's body frame for a `Keypoints` track (see module docstring).

    NaN in head or rump gives NaN beta and feet in that frame; NaN in a foot gives NaN for that foot.
    """
    head, rump = kp.role("head"), kp.role("rump")
    try:
        facing = facing_direction(head, rump)
    except KeypointsError as e:
        raise KeypointsError(f"{kp.source}: {e}") from None
    xy = kp.xy.copy()
    if facing < 0:
        xy[..., 0] = -xy[..., 0]
    head, rump, feet = xy[:, 0], xy[:, 1], xy[:, 2:]
    beta = body_angle(head, rump)
    origin = body_origin(head, rump)
    feet_b = to_body_frame(feet, origin[:, None, :], beta[:, None])
    dist = np.linalg.norm(head - rump, axis=-1)
    if not np.isfinite(dist).any():
        raise KeypointsError(f"{kp.source}: head and rump are never both present")
    return BodyTrack(
        beta=unwrap_angle(beta),
        feet=feet_b,
        body_length=float(np.nanmedian(dist)),
        fps=kp.fps,
        t=kp.t,
        origin=origin,
        facing=facing,
        source=kp.source,
        inferred=tuple(kp.inferred),
    )
