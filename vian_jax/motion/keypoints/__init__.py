"""Keypoints from pose-estimator files (paper pipeline steps 1-2).

Read DeepLabCut output or a flat keypoint table (`load_keypoints`), keep the frames worth using
(`choose_frames`: ``frames=START:STOP`` or the longest stretch in view), map its body parts onto six roles (`ROLES`: head, rump
and the feet FR, FL, RR, RL; the far-side feet of a near-side-only clip are built by
`build_far_side`), check that the motion agrees with the mapping, clean the tracks (likelihood cut-off, NaN as missing, left/right swap
repair, frozen points and jumps read as missing (`glitches`), gap interpolation, y flipped to point up), and express the feet in the animal's body frame
(`body_frame`, the paper's beta and x_body / y_body equations). `write_overlay` draws the result on
the video; `write_dlc_csv` writes DeepLabCut-style CSVs (the example clips and the mocap projection
use it). See docs/keypoints.md.
"""

from vian_jax.motion.keypoints.body import (
    BodyTrack,
    body_angle,
    body_frame,
    body_origin,
    facing_direction,
    to_body_frame,
    unwrap_angle,
)
from vian_jax.motion.keypoints.clean import (
    Gap,
    Outlier,
    Swap,
    apply_likelihood_cutoff,
    drop_outliers,
    fix_pair_swaps,
    flip_y,
    interpolate_gaps,
    mask_non_finite,
)
from vian_jax.motion.keypoints.core import FOOT_PAIRS, FPS_RANGE, GAIT_PERIOD_RANGE_S, Keypoints, load_keypoints
from vian_jax.motion.keypoints.dlc import DEFAULT_SCORER, DlcTable, read_dlc, read_sidecar, sidecar_path, write_dlc_csv
from vian_jax.motion.keypoints.errors import KeypointsError, KeypointsWarning
from vian_jax.motion.keypoints.frames import FrameChoice, choose_frames, parse_frames
from vian_jax.motion.keypoints.glitches import Glitch, find_glitches
from vian_jax.motion.keypoints.nearside import build_far_side
from vian_jax.motion.keypoints.mapping import (
    BUILTIN_MAPPINGS,
    FEET,
    ROLES,
    guess_mapping,
    mapping_overrides,
    parse_mapping,
    resolve_mapping,
)
from vian_jax.motion.keypoints.video import draw_keypoints, video_info, write_overlay

__all__ = [
    "BUILTIN_MAPPINGS",
    "BodyTrack",
    "DEFAULT_SCORER",
    "DlcTable",
    "FEET",
    "FrameChoice",
    "FOOT_PAIRS",
    "FPS_RANGE",
    "GAIT_PERIOD_RANGE_S",
    "Gap",
    "Glitch",
    "Keypoints",
    "KeypointsError",
    "KeypointsWarning",
    "Outlier",
    "ROLES",
    "Swap",
    "apply_likelihood_cutoff",
    "body_angle",
    "body_frame",
    "body_origin",
    "build_far_side",
    "choose_frames",
    "draw_keypoints",
    "drop_outliers",
    "facing_direction",
    "find_glitches",
    "fix_pair_swaps",
    "flip_y",
    "guess_mapping",
    "interpolate_gaps",
    "load_keypoints",
    "mapping_overrides",
    "mask_non_finite",
    "parse_frames",
    "parse_mapping",
    "read_dlc",
    "read_sidecar",
    "resolve_mapping",
    "sidecar_path",
    "to_body_frame",
    "unwrap_angle",
    "video_info",
    "write_dlc_csv",
    "write_overlay",
]
