"""What a user reads on figures and in the players: whole clip names, why no window opens, no GLFW noise."""

import os
import subprocess
import sys

from vian_jax.config import clip_label

MOUSE = "data/PCCD3_Mouse17_25mm_run3-6DLC_resnet50_SIMINewOct24shuffle1_200000.csv"


def test_a_clip_label_drops_deeplabcuts_scorer_and_fits_whole():
    assert clip_label(MOUSE) == "PCCD3_Mouse17_25mm_run3-6"
    assert clip_label("videos/walk1DLC_resnet50_horsesJan1shuffle1_100000.h5") == "walk1"
    assert clip_label("horse_walk") == "horse_walk"
    long = "clips/a_very_long_name_of_a_clip_someone_filmed_of_their_horse_walking_2026.csv"
    label = clip_label(long, 30)
    assert len(label) == 30 and label.startswith("a_very_long_n") and label.endswith("walking_2026") and "..." in label


def test_a_reference_figures_title_names_the_clip_whole():
    from types import SimpleNamespace

    from vian_jax.motion import plots

    ref = SimpleNamespace(meta=(("source", MOUSE), ("variant", "vian")))
    assert plots._title(ref, "Contact reference") == "Contact reference — PCCD3_Mouse17_25mm_run3-6 (vian)"


def test_importing_the_package_without_a_display_picks_egl_before_mujoco():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    code = "import vian_jax.learn.train, os, mujoco; print(os.environ.get('MUJOCO_GL'))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "egl"
    assert "GLFW" not in proc.stdout + proc.stderr and "DISPLAY environment variable" not in proc.stderr
