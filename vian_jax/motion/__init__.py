"""Motion from keypoints: the animal's clip becomes the reference the robot imitates.

* `keypoints`: pose-estimator files read, mapped onto head, rump and four feet, cleaned, and put
  in the animal's body frame (`load_keypoints`, `body_frame`).
* `period`: the gait period (`estimate_period`) and the resampling around X-11.
* `x11`: additive X-11 in JAX (`decompose`), the seasonal pattern of each foot.
* `reference`: the motion adaptor, a clip's gait cycle or key-frame motion scaled to the A1
  (`build_reference`, `build_aperiodic_reference`, `Reference`, `save_reference`, `load_reference`);
  a package whose `__init__` names its modules (record, contact rules, stance timing, folding, gait
  figures, the two adaptors, files).
* `keyframes`: the key frames of an aperiodic clip (`select_keyframes`).
* `plots`: the reference's figures; `reference_cli`: ``python -m vian_jax.reference``.

Nothing here imports the simulation or the learning (`tests/test_structure.py` checks it).
"""

from vian_jax._lazy import lazy_attributes

MODULES = ("keypoints", "period", "x11", "reference", "keyframes", "plots", "reference_cli")
NAMES = {
    "load_keypoints": "keypoints", "body_frame": "keypoints", "Keypoints": "keypoints",
    "estimate_period": "period",
    "decompose": "x11",
    "Reference": "reference", "build_reference": "reference", "build_aperiodic_reference": "reference",
    "save_reference": "reference", "load_reference": "reference",
    "select_keyframes": "keyframes",
}
__getattr__, __dir__ = lazy_attributes(__name__, MODULES, NAMES)
__all__ = [*MODULES, *NAMES]
