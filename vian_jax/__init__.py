"""vian_jax: a Unitree A1 imitates an animal's gait or backflip from video keypoints (VIAN) in MJX.

The folders follow the pipeline, each stage reading only those before it:

* `vian_jax.motion`: keypoints -> period -> X-11 -> reference (the motion adaptor, key frames, figures);
* `vian_jax.sim`: the A1 model, the MJX environments, rewards, domain randomization, the deployed controller;
* `vian_jax.learn`: the task registry (`tasks`), the run folder (`runs`), training (Brax PPO),
  evaluation (MJX and the MuJoCo C engine), export, video.

Beside them: `config` (the one configuration object) and `conf/` (its Hydra defaults), `cli`,
`examples` (the built-in clips) and the A1's MJCF files. The commands
``python -m vian_jax.train|evaluate|reference|video|export|play|backflip_eval`` are modules here
that only call their stage module's `main` (importing one does nothing).
"""

from pathlib import Path

from vian_jax._gl import default_gl

__version__ = "0.1.0"

# MuJoCo picks its OpenGL backend when first imported: without a display, EGL, as the commands do,
# so that a notebook or a script that imports vian_jax before mujoco never gets GLFW's start-up warnings.
default_gl()

_PACKAGED_MODEL = Path(__file__).resolve().parent / "assets" / "a1_mjcf"
_REPOSITORY_MODEL = Path(__file__).resolve().parent.parent / "assets" / "a1_mjcf"
#: The A1 MJCF files written for this project: the copy an installed wheel carries
#: (``vian_jax/assets/a1_mjcf``, built from the repository's folder by setup.py), else the
#: repository's own ``assets/a1_mjcf`` (an editable install or a checkout on PYTHONPATH).
ASSETS_DIR = _PACKAGED_MODEL if _PACKAGED_MODEL.is_dir() else _REPOSITORY_MODEL
