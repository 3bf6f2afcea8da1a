"""Real-motion clips for training: dog mocap takes of different gaits as DeepLabCut files.

    python experiments/mocap_clips.py --out real_clips [--check]

For each take in `CLIPS` (a pace, a trot and a canter of the same dog, from
``$VIAN_SHARED/data/dog_mocap``, docs/data.md), its steady segment is filmed and damaged by
`vian_jax.examples.damage` as a user's clip would be (a panning camera, pixel noise, far-side feet
occluded with low likelihood) and written to ``OUT/<name>.csv`` + sidecar (+ ``.truth.json``).
The clips are derived from CC BY-NC data: keep them out of the repository (``/real_clips/`` is
git-ignored). Prints the training command of each; ``--check`` also builds each one's reference on
the CPU (``python -m vian_jax.reference``) and reports which succeed and which are refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

from vian_jax.examples.damage import Damage, damage, load_scene

ROOT = Path(__file__).resolve().parents[1]
#: The dog motion capture (docs/data.md): VIAN_SHARED/data/dog_mocap, by default beside the clone.
MOCAP = Path(os.environ.get("VIAN_SHARED", ROOT.parent / "shared")) / "data" / "dog_mocap"
#: name -> (take, gait by the 3D truth). The takes' own names say "walk" and "run"; what the dog does
#: in their steady segments is measured (docs/gait_accuracy.md, "Mocap takes").
CLIPS: dict[str, tuple[str, str]] = {
    "dog_pace": ("dog_walk00_joint_pos.txt", "pace (lateral pairs FR+RR, FL+RL), 1.1 m/s"),
    "dog_trot_real": ("dog_walk04_joint_pos.txt", "trot (diagonal pairs), 1.9 m/s"),
    "dog_canter": ("dog_run02_joint_pos.txt", "canter/gallop (FR, RR, RL, FL), 3.2 m/s"),
}
#: Moderate damage: what a pose estimator on a good side-view video gives.
DAMAGE = Damage(noise_px=1.5, occlusion_px=20.0, n_occlusions=8, max_occlusion=3)
CAMERA = {"pan": "follow", "yaw_deg": 5.0}


def write_clips(out: Path, mocap: Path = MOCAP, seed: int = 0) -> dict[str, Path]:
    """Write every clip of `CLIPS` to `out`; returns name -> CSV path."""
    paths = {}
    for i, (name, (take, _)) in enumerate(CLIPS.items()):
        scene = load_scene(mocap / take)
        camera = dataclasses.replace(scene.camera, **CAMERA)
        clip = damage(scene, camera, dataclasses.replace(DAMAGE, seed=seed + i))
        paths[name] = clip.write(out / f"{name}.csv")
    return paths


def train_command(path: Path, fps: float) -> str:
    """The training command a user types for clip `path`."""
    return f"python -m vian_jax.train clip={path} mapping=vian fps={fps:g}"


def check(path: Path) -> tuple[bool, str]:
    """Build the clip's reference on the CPU as a user would; (ok, its period and footfall lines, or the error)."""
    res = subprocess.run(
        [sys.executable, "-m", "vian_jax.reference", str(path), "--out", str(path.with_suffix(".npz"))],
        capture_output=True, text=True, cwd=ROOT,
    )
    lines = [ln.strip() for ln in (res.stdout + res.stderr).splitlines() if ln.strip()]
    if res.returncode == 0:
        found = [ln for ln in res.stdout.splitlines() if ln.strip().startswith(("period", "footfall order"))]
        return True, "; ".join(ln.strip() for ln in found) or lines[-1]
    errors = [ln for ln in lines if re.match(r"^[\w.]*(Error|Exception)\b", ln)]
    return False, (errors or lines or [f"exit {res.returncode}"])[-1]


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    import json

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for the clips (keep it out of git: real_clips/)")
    ap.add_argument("--mocap", type=Path, default=MOCAP)
    ap.add_argument("--check", action="store_true", help="also build each reference on the CPU")
    args = ap.parse_args(argv)
    if not args.mocap.is_dir():
        ap.error(f"{args.mocap}: no dog mocap folder (set VIAN_SHARED or --mocap; docs/data.md)")
    refused = 0
    for name, path in write_clips(args.out, args.mocap).items():
        t = json.loads(path.with_suffix(".truth.json").read_text())
        print(f"{name}: {CLIPS[name][1]}; {t['image_frames']} frames, truth period {t['period_s']:.3f} s, "
              f"{t['n_cycles']:.1f} cycles, footfall {' -> '.join(t['footfall_beats'])}")
        print(f"  {train_command(path, t['fps'])}")
        if args.check:
            ok, line = check(path)
            refused += not ok
            print(f"  reference: {'ok' if ok else 'REFUSED'}: {line}")
    return 1 if refused else 0


if __name__ == "__main__":
    raise SystemExit(main())
