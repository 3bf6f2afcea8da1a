"""Motion adaptor output: the reference arrays that drive the robot (paper, "Motion Adaptor").

`Reference` is the contract between the video side (keypoints, X-11, keyframes) and the
simulation side (environments, rewards). Its arrays are sampled on a regular grid of `n` samples
that spans one gait cycle (periodic clips, indexed by phase in [0, 1)) or the whole clip
(aperiodic clips such as a backflip, indexed by normalized time in [0, 1]).

Feet follow the robot's (the vendor's) order: FR, FL, RR, RL. Axes per foot: (forward x, height z)
in the body frame, metres, already scaled to the A1's reach (paper eq. for f_i(t)).

Building a reference (docs/reference.md has every choice with its paper equation):

* :func:`build_reference` (gaits): period (:mod:`vian_jax.motion.period`), X-11 per foot and axis
  (seasonal S), :func:`scale_to_robot`, :func:`fold_cycles`, :func:`contact_from_height`,
  :func:`foot_velocity`; ``use_x11=False`` is the paper's "RL" ablation (raw minus mean, same scaling).
* :func:`build_aperiodic_reference` (backflip): the whole clip, no folding, key frames
  (:mod:`vian_jax.motion.keyframes`).
* :func:`save_reference` / :func:`load_reference`: ``.npz`` with :data:`FORMAT_VERSION`.
* ``python -m vian_jax.reference INPUT --out ref.npz [--figures DIR]``: the command line, in
  :mod:`vian_jax.motion.reference_cli` (it draws the figures of :mod:`vian_jax.motion.plots`, which reads this package).

The modules, each importing only those above it:

* `core`: the `Reference` record, its sampling (`sample`, `gait_phase`), `sine_reference`, the
  errors, and the adaptor's other records (`StanceTimes`, `GaitSummary`, `ReferenceDetails`).
* `contact`: the contact rules on one folded cycle (speed or height, one swing per cycle) and the
  touch-down phases (`stance_onsets`).
* `stance`: stance timing on the clip's frames (`ground_speed_score`, `stance_times`,
  `stance_figures_frames`, `stance_in_time`).
* `clip`: the track cut to the frames worth using, its feet in the level or body frame
  (`gait_series`) and the ground line under them (`ground_line`).
* `fold`: scaling to the robot (`scale_to_robot`), folding and unfolding cycles, `foot_velocity`.
* `timed`: the time-indexed reference (`time_reference`) and its one-cycle view.
* `checks`: contradictions between the gait figures (`gait_checks`, `GaitWarning`).
* `summary`: the gait figures (`gait_summary`, `footfall_order`) and `describe`.
* `gait`: `build_reference`, the gait adaptor step by step.
* `aperiodic`: `build_aperiodic_reference`, the adaptor for a whole clip with key frames.
* `files`: `save_reference` and `load_reference`.
"""

from vian_jax.motion.reference.core import (
    DEFAULT_DELTA,
    FOOT_NAMES,
    FORMAT_VERSION,
    gait_phase,
    GaitSummary,
    Reference,
    ReferenceBuildError,
    ReferenceDetails,
    ReferenceFileError,
    sample,
    sine_reference,
    StanceTimes,
)
from vian_jax.motion.reference.contact import (
    contact_from_height,
    contact_from_speed,
    contact_from_stance,
    contact_rule,
    CONTACTS,
    DEFAULT_GAMMA,
    DEFAULT_STANCE_SPEED,
    single_swing_contact,
    stance_onsets,
    stance_runs,
    stance_speed_score,
)
from vian_jax.motion.reference.stance import (
    body_speed_frames,
    foot_speed_frames,
    ground_speed_score,
    STANCE_SMOOTH,
    stance_figures_frames,
    stance_in_time,
    stance_times,
)
from vian_jax.motion.reference.clip import FRAMES, gait_series, ground_line, GROUNDS, level_feet, MAX_BODY_GAP_S, world_feet
from vian_jax.motion.reference.fold import (
    DEFAULT_LIFT_RANGE,
    DEFAULT_STRIDE_RANGE,
    fold_cycles,
    foot_velocity,
    scale_to_robot,
    unfold_cycles,
    whole_cycles,
)
from vian_jax.motion.reference.timed import fold_time_reference, time_reference
from vian_jax.motion.reference.checks import (
    forward_touchdowns,
    gait_checks,
    GaitWarning,
    MAX_ASYMMETRY,
    MAX_DUTY_MISMATCH,
    MAX_TOUCHDOWN_DISAGREEMENT,
)
from vian_jax.motion.reference.summary import describe, footfall_order, gait_summary
from vian_jax.motion.reference.gait import build_reference, DEFAULT_GRID, DEFAULT_SEASONAL_MA, DEFAULT_SIGMA_LIMITS
from vian_jax.motion.reference.aperiodic import build_aperiodic_reference, DEFAULT_APERIODIC_SMOOTH_S
from vian_jax.motion.reference.files import load_reference, save_reference

__all__ = [
    "CONTACTS",
    "DEFAULT_APERIODIC_SMOOTH_S",
    "DEFAULT_DELTA",
    "DEFAULT_GAMMA",
    "DEFAULT_GRID",
    "DEFAULT_LIFT_RANGE",
    "DEFAULT_SEASONAL_MA",
    "DEFAULT_SIGMA_LIMITS",
    "DEFAULT_STANCE_SPEED",
    "DEFAULT_STRIDE_RANGE",
    "FOOT_NAMES",
    "FORMAT_VERSION",
    "FRAMES",
    "GROUNDS",
    "GaitSummary",
    "GaitWarning",
    "MAX_ASYMMETRY",
    "MAX_BODY_GAP_S",
    "MAX_DUTY_MISMATCH",
    "MAX_TOUCHDOWN_DISAGREEMENT",
    "Reference",
    "ReferenceBuildError",
    "ReferenceDetails",
    "ReferenceFileError",
    "STANCE_SMOOTH",
    "StanceTimes",
    "body_speed_frames",
    "build_aperiodic_reference",
    "build_reference",
    "contact_from_height",
    "contact_from_speed",
    "contact_from_stance",
    "contact_rule",
    "describe",
    "fold_cycles",
    "fold_time_reference",
    "foot_speed_frames",
    "foot_velocity",
    "footfall_order",
    "forward_touchdowns",
    "gait_checks",
    "gait_phase",
    "gait_series",
    "gait_summary",
    "ground_line",
    "ground_speed_score",
    "level_feet",
    "load_reference",
    "sample",
    "save_reference",
    "scale_to_robot",
    "sine_reference",
    "single_swing_contact",
    "stance_figures_frames",
    "stance_in_time",
    "stance_onsets",
    "stance_runs",
    "stance_speed_score",
    "stance_times",
    "time_reference",
    "unfold_cycles",
    "whole_cycles",
    "world_feet",
]
