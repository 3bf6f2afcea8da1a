"""vian_jax: a Unitree A1 imitates an animal's gait or backflip from video keypoints (VIAN) in MJX.

Pipeline (one module each): keypoints -> x11 -> reference (motion adaptor, keyframes) -> envs
(MJX A1, rewards, randomize) -> train (Brax PPO) -> evaluate. A run folder's parts (config, clip,
reference, env, policy) are loaded by `runs`; the tasks (gait, backflip) are registered in `tasks`.
"""

from pathlib import Path

__version__ = "0.1.0"

_PACKAGED_MODEL = Path(__file__).resolve().parent / "assets" / "a1_mjcf"
_REPOSITORY_MODEL = Path(__file__).resolve().parent.parent / "assets" / "a1_mjcf"
#: The A1 MJCF files written for this project: the copy an installed wheel carries
#: (``vian_jax/assets/a1_mjcf``, built from the repository's folder by setup.py), else the
#: repository's own ``assets/a1_mjcf`` (an editable install or a checkout on PYTHONPATH).
ASSETS_DIR = _PACKAGED_MODEL if _PACKAGED_MODEL.is_dir() else _REPOSITORY_MODEL
