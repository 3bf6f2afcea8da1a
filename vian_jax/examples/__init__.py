"""Built-in example clips, so that the pipeline runs with no user data.

Three side-view keypoint tracks in DeepLabCut's CSV format, made by `vian_jax.examples.generate`
(see its docstring for the biomechanics and their sources), each with a JSON sidecar holding fps,
image size and the generator's ground truth:

- ``horse_walk``: lateral-sequence walk of a horse, 6 s at 30 fps;
- ``dog_trot``: trot of a medium dog walking to the left, 4 s at 60 fps;
- ``backflip``: standing backflip of a medium dog, 3 s at 60 fps.
"""

from __future__ import annotations

import json
from pathlib import Path

from vian_jax.motion.keypoints import Keypoints, load_keypoints

#: The example clips' names.
NAMES: tuple[str, ...] = ("horse_walk", "dog_trot", "backflip")
#: Folder of the shipped clips (the generator's default output).
DATA_DIR = Path(__file__).resolve().parent / "data"


def example_path(name: str) -> Path:
    """Path of the shipped CSV of example `name` (one of `NAMES`)."""
    if name not in NAMES:
        raise KeyError(f"unknown example {name!r}; examples are {list(NAMES)}")
    path = DATA_DIR / f"{name}.csv"
    if not path.exists():
        raise FileNotFoundError(
            f"{path} is missing; regenerate it with: python -m vian_jax.examples.generate"
        )
    return path


def clip_path(clip: str) -> Path:
    """The file a run's ``clip=`` names: a built-in clip's CSV (one of `NAMES`), else the path given
    (``~`` expanded). FileNotFoundError naming the value when it is neither."""
    if clip in NAMES:
        return example_path(clip)
    path = Path(clip).expanduser()
    if path.is_dir():
        raise FileNotFoundError(f"clip={clip!r}: is a directory; expected a keypoint file or a built-in clip"
                                f" ({', '.join(NAMES)})")
    if not path.is_file():
        raise FileNotFoundError(f"clip={clip!r}: no such file, and not a built-in clip (built-in: {', '.join(NAMES)})")
    return path


def load_example(name: str, **kwargs) -> Keypoints:
    """The example clip `name` read with `load_keypoints` (mapping "vian"; kwargs passed on)."""
    kwargs.setdefault("mapping", "vian")
    return load_keypoints(example_path(name), **kwargs)


def example_truth(name: str) -> dict:
    """The generator's ground truth for example `name`, from its sidecar.

    Gaits: period_s, period_frames, stride_frequency_hz, stride_length_m, speed_m_s, duty_factor and
    phase_offsets (touchdown after FR's, in cycles) per foot FR, FL, RR, RL, footfall_order,
    swing_height_m, body_length_m, pixels_per_metre, facing, and the tracking errors put in
    ("tracking": occlusions, swaps, noise). Backflip: events_s (crouch_start, front_liftoff,
    takeoff, hind_touchdown, front_touchdown, stand), flight_time_s, rotation_rad, beta_start_rad,
    beta_end_rad, flight_angular_velocity_rad_s, peak_origin_height_m, ...
    """
    side = example_path(name).with_suffix(".json")
    return json.loads(side.read_text())["truth"]


__all__ = ["DATA_DIR", "NAMES", "clip_path", "example_path", "example_truth", "load_example"]
