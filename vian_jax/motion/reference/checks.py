"""Contradictions between the gait figures of a one-cycle reference (`gait_checks`): touch-downs
by contact against the end of the forward swing, the girdles' symmetry, their duty factors."""

from __future__ import annotations

import numpy as np

from vian_jax.motion.reference.core import FOOT_NAMES, GaitSummary, Reference


class GaitWarning(UserWarning):
    """Gait figures of a reference that contradict each other (see :func:`gait_checks`)."""


#: Touch-down by the contact and by forward position (end of the forward swing) further apart than
#: this are a contradiction [cycles]; a touch-down after the end of the forward swing may also lag it
#: by up to a quarter of the swing (the foot is drawn back before it lands, as in a canter or gallop).
MAX_TOUCHDOWN_DISAGREEMENT = 0.1
#: Left and right feet of a girdle whose touch-downs are further than this from half a cycle apart
#: are asymmetric (canter, gallop, bound); one girdle so and the other half a cycle apart fits no gait [cycles].
MAX_ASYMMETRY = 0.15
#: Left and right duty factors of a girdle further apart than this are a contradiction.
MAX_DUTY_MISMATCH = 0.15


def forward_touchdowns(x: np.ndarray) -> np.ndarray:
    """(F,) touch-down phase by forward position: where each foot's forward x (n, F) of one cycle,
    relative to the body, is largest (the end of the swing), sub-sample by a parabola."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    k = np.argmax(x, axis=0)
    a, b, c = x[(k - 1) % n, np.arange(x.shape[1])], x[k, np.arange(x.shape[1])], x[(k + 1) % n, np.arange(x.shape[1])]
    den = a - 2.0 * b + c
    shift = np.where(den < 0, 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)
    return np.mod((k + np.clip(shift, -0.5, 0.5)) / n, 1.0)


def gait_checks(ref: Reference, summary: GaitSummary) -> tuple:
    """Contradictions between the gait figures of a one-cycle reference, one sentence each.

    - a foot's touch-down by its contact and by forward position (the end of its forward swing,
      :func:`forward_touchdowns`) more than :data:`MAX_TOUCHDOWN_DISAGREEMENT` apart, or, when the
      touch-down follows the end of the forward swing, more than a quarter of the swing (1 - duty) / 4
      after it (a foot drawn back before it lands);
    - one girdle's left and right touch-downs half a cycle apart (a walk, trot or pace) and the other
      girdle's not (more than :data:`MAX_ASYMMETRY` from half a cycle): no gait has both; both
      asymmetric is a canter, gallop or bound, and not warned about;
    - left and right duty factors of a girdle more than :data:`MAX_DUTY_MISMATCH` apart.
    """
    out = []
    foot = np.asarray(ref.foot, dtype=np.float64)
    td_x = forward_touchdowns(foot[..., 0])
    for i, name in enumerate(FOOT_NAMES):
        if not np.isfinite(summary.touchdown[i]):
            continue
        lag = float(np.mod(summary.touchdown[i] - td_x[i] + 0.5, 1.0) - 0.5)  # > 0: after the forward swing
        allowed = max(MAX_TOUCHDOWN_DISAGREEMENT, (1.0 - float(summary.duty[i])) / 4.0) if lag > 0 else MAX_TOUCHDOWN_DISAGREEMENT
        if abs(lag) > allowed:
            out.append(
                f"{name} touches down at phase {np.mod(summary.touchdown[i] - summary.touchdown[0], 1.0):.2f} "
                f"(rel. FR) by its contact but ends its forward swing at {np.mod(td_x[i] - summary.touchdown[0], 1.0):.2f}; "
                "the contact or the footfall order is not to be trusted"
            )
    gaps = {}
    for a, b, girdle in ((1, 0, "fore"), (3, 2, "hind")):
        gaps[girdle] = (a, b, np.mod(summary.touchdown[a] - summary.touchdown[b], 1.0))
        if abs(summary.duty[a] - summary.duty[b]) > MAX_DUTY_MISMATCH:
            out.append(
                f"the {girdle} duty factors differ ({FOOT_NAMES[b]} {summary.duty[b]:.2f}, {FOOT_NAMES[a]} "
                f"{summary.duty[a]:.2f}) by more than {MAX_DUTY_MISMATCH:g}"
            )
    odd = {g: bool(np.isfinite(v[2]) and abs(v[2] - 0.5) > MAX_ASYMMETRY) for g, v in gaps.items()}
    if odd["fore"] != odd["hind"]:
        girdle, other = ("fore", "hind") if odd["fore"] else ("hind", "fore")
        a, b, gap = gaps[girdle]
        out.append(
            f"the {girdle} feet touch down {gap:.2f} cycle apart ({FOOT_NAMES[b]} {summary.offsets[b]:.2f}, "
            f"{FOOT_NAMES[a]} {summary.offsets[a]:.2f}), not half a cycle as the {other} feet and as in a walk, trot or pace"
        )
    return tuple(out)
