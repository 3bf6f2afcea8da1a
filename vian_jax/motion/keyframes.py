"""Key frames of an aperiodic clip (paper, "Motion Adaptor", eq. for theta_mean; used for the backflip).

Paper rule: frame t is a key frame when the mean joint angle "reaches the local maximum value with
threshold delta_angle":

    theta_mean(t) - theta_mean(t-1) > theta_mean(t+1) - theta_mean(t) + delta_angle

i.e. the angle's rate of change drops by more than ``delta_angle`` (radians per frame) at t: a
second difference below ``-delta_angle`` (:func:`keyframe_mask`).

Mean joint angle from a 2D track (:func:`mean_joint_angle`). A side view gives no joint angles,
only the head, rump and four feet, so each leg is read as a two-segment chain (upper and lower leg
of equal length) from its root on the body axis to its foot. Its flexion (the knee / elbow angle,
0 when the leg is straight) follows from the root-foot distance d_i alone:

    d_i = 2 l cos(kappa_i / 2)   =>   kappa_i(t) = 2 arccos(d_i(t) / max_t d_i)
    theta_mean(t) = mean_i kappa_i(t)

with the fully extended length 2 l taken as the longest root-foot distance of the clip. Roots: the
fore legs at +``root`` L and the hind legs at -``root`` L along the head-rump axis from the body
origin (L the body length, ``root`` = 0.3, about where shoulder and hip sit between nose and tail
base). Flexion is the joint motion that a jump is made of: it rises through the crouch, falls in
the push-off, rises in the tuck, falls as the legs reach for the ground and rises again when the
landing is absorbed. The paper's rule marks where its rise stops (the end of a flexion), i.e. the
deepest crouch, the tuck after take-off, the end of the tuck before landing and the absorbed landing.
(The legs' swing angle about the root and the trunk angle beta were tried too: their sharp changes
are only at take-off and landing, and the rule missed the crouch; docs/reference.md.)

Noise makes single-frame second differences useless, so the angle is smoothed first (Gaussian,
``smooth`` frames standard deviation), candidates closer than ``min_spacing`` frames are thinned to
the strongest one (largest drop of the rate), and the first and last frames are always key frames.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.ndimage

#: Default threshold on the drop of the angle's rate [rad / frame^2] after smoothing.
DEFAULT_DELTA_ANGLE = 0.004
#: Default Gaussian smoothing of theta_mean before the rule [frames, std].
DEFAULT_SMOOTH = 3.0
#: The same two defaults in seconds, for clips at other frame rates: 0.004 rad/frame^2 and 3 frames at 60 fps.
DEFAULT_DELTA_ANGLE_S2 = DEFAULT_DELTA_ANGLE * 60.0**2
DEFAULT_SMOOTH_S = DEFAULT_SMOOTH / 60.0
#: Leg roots on the body axis, as a fraction of the body length from the body origin.
DEFAULT_ROOT = 0.3


@jax.jit
def keyframe_mask(theta_mean: jax.Array, delta_angle: float | jax.Array) -> jax.Array:
    """The paper's key-frame rule on a sequence ``theta_mean`` (T,) [rad]: bool (T,).

    ``mask[t]`` is True when theta(t) - theta(t-1) > theta(t+1) - theta(t) + delta_angle, for
    1 <= t <= T-2; the first and last frames (which lack a neighbour) are False here.
    """
    th = jnp.asarray(theta_mean)
    before = th[1:-1] - th[:-2]
    after = th[2:] - th[1:-1]
    inner = before > after + delta_angle
    false = jnp.zeros((1,), dtype=bool)
    return jnp.concatenate([false, inner, false])


def rate_drop(theta_mean: np.ndarray) -> np.ndarray:
    """(T,) the drop of the rate at each frame, (th(t)-th(t-1)) - (th(t+1)-th(t)); 0 at both ends."""
    th = np.asarray(theta_mean, dtype=np.float64)
    out = np.zeros_like(th)
    out[1:-1] = (th[1:-1] - th[:-2]) - (th[2:] - th[1:-1])
    return out


def mean_joint_angle(feet: np.ndarray, body_length: float, *, root: float = DEFAULT_ROOT) -> np.ndarray:
    """theta_mean(t) (T,) [rad]: the mean over the four legs of the virtual knee flexion
    kappa_i = 2 arccos(d_i / max_t d_i) (module docstring), from body-frame feet (T, 4, 2)
    (FR, FL, RR, RL; forward x, height z) and the body length in the same unit.
    """
    feet = np.asarray(feet, dtype=np.float64)
    if feet.ndim != 3 or feet.shape[1:] != (4, 2):
        raise ValueError(f"feet must have shape (T, 4, 2), got {feet.shape}")
    r = float(root) * float(body_length)
    roots = np.array([[r, 0.0], [r, 0.0], [-r, 0.0], [-r, 0.0]])
    d = np.linalg.norm(feet - roots, axis=-1)
    dmax = d.max(axis=0)
    if np.any(~(dmax > 0)):
        raise ValueError("mean_joint_angle: a foot never leaves its leg root; expected a moving leg")
    kappa = 2.0 * np.arccos(np.clip(d / dmax, 0.0, 1.0))
    return kappa.mean(axis=-1)


def select_keyframes(
    theta_mean: np.ndarray,
    *,
    delta_angle: float = DEFAULT_DELTA_ANGLE,
    smooth: float = DEFAULT_SMOOTH,
    min_spacing: int = 5,
) -> np.ndarray:
    """Key frames of a clip: sorted int frame indices, always including the first and last frame.

    ``theta_mean`` (T,) is smoothed with a Gaussian of ``smooth`` frames standard deviation (0: none);
    the frames that pass :func:`keyframe_mask` with ``delta_angle`` are thinned greedily, strongest
    :func:`rate_drop` first, so that no two key frames (first and last included) are closer than
    ``min_spacing`` frames.
    """
    th = np.asarray(theta_mean, dtype=np.float64)
    if th.ndim != 1 or th.size < 2:
        raise ValueError(f"theta_mean must have shape (T,) with T >= 2, got {th.shape}")
    if not np.all(np.isfinite(th)):
        raise ValueError("theta_mean contains NaN/inf; expected a gap-free angle sequence")
    if smooth > 0:
        th = scipy.ndimage.gaussian_filter1d(th, float(smooth), mode="nearest")
    mask = np.asarray(keyframe_mask(jnp.asarray(th), float(delta_angle)))
    drop = rate_drop(th)
    last = th.size - 1
    chosen = [0, last]
    for t in sorted(np.nonzero(mask)[0].tolist(), key=lambda i: -drop[i]):
        if all(abs(t - c) >= min_spacing for c in chosen):
            chosen.append(int(t))
    return np.array(sorted(set(chosen)), dtype=np.int64)
