"""MuJoCo's OpenGL backend where no display exists, chosen before mujoco is first imported.

Imports nothing of the package, so that `vian_jax/__init__.py` and `vian_jax.cli` can both use it.
"""

from __future__ import annotations

import os
import sys


def has_display() -> bool:
    """Whether a window can be opened here (an X11 or Wayland display is set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def default_gl() -> None:
    """Where no display exists and MUJOCO_GL is unset, MuJoCo renders through EGL (as training's
    video does) instead of GLFW, which needs a display and prints "DISPLAY environment variable is
    missing" and "GLFW library is not initialized" before failing. MuJoCo reads MUJOCO_GL when first
    imported, so this runs before that (at the package's import and in `vian_jax.cli.quiet_third_party`)."""
    if not has_display() and "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", "egl")
