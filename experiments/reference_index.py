"""How far a time-indexed reference is from the folded cycle: per clip and pattern (X-11 / raw).

    python experiments/reference_index.py [CLIP...] [--mapping NAME] [--out FILE.json]

For each clip (built-in name or keypoint file) and pattern (X-11 seasonal for vian/x11, raw for
rl/rl_folded) it builds the folded reference and `reference.time_reference` from the same details
and prints the K cycles used, the RMS and largest difference of each cycle's samples from the
folded cycle at the same phase (x and z, mm; the robot-scale foot positions) and the fraction of
samples whose contact differs. X-11's seasonal is (nearly) periodic, so for it the two indexings
nearly coincide; the raw pattern carries each cycle's own deviations.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def compare(clip: str, use_x11: bool, mapping: str | None = None) -> dict:
    """The time-vs-cycle differences of `clip` (see the module docstring)."""
    from vian_jax.learn.runs import clip_path
    from vian_jax.motion import reference as R
    from vian_jax.motion.keypoints import body_frame, load_keypoints

    track = body_frame(load_keypoints(clip_path(clip), mapping=mapping))
    ref, details = R.build_reference(track, use_x11=use_x11, return_details=True)
    tr = R.time_reference(ref, details)
    K, n = tr.cycles, ref.n
    diff = np.asarray(tr.foot, np.float64).reshape(K, n, 4, 2) - np.asarray(ref.foot, np.float64)[None]
    contact = np.asarray(tr.contact).reshape(K, n, 4) != np.asarray(ref.contact)[None]
    return {
        "clip": clip, "pattern": "x11" if use_x11 else "raw", "cycles": K, "period_s": float(ref.period),
        "rms_mm": (1e3 * np.sqrt((diff**2).mean(axis=(0, 1, 2)))).round(2).tolist(),
        "max_mm": (1e3 * np.abs(diff).max(axis=(0, 1, 2))).round(2).tolist(),
        "contact_differs": round(float(contact.mean()), 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("clips", nargs="*", default=["horse_walk", "dog_trot"], help="built-in clips or keypoint files")
    parser.add_argument("--mapping", default=None, help="body-part mapping of keypoint files")
    parser.add_argument("--out", default=None, help="also write the rows as JSON")
    args = parser.parse_args()
    rows = []
    print("| clip | pattern | cycles K | RMS x, z (mm) | max x, z (mm) | contact differs |")
    print("|---|---|---|---|---|---|")
    for clip in args.clips:
        for use_x11 in (True, False):
            r = compare(clip, use_x11, args.mapping)
            rows.append(r)
            print(f"| {Path(clip).stem} | {r['pattern']} | {r['cycles']} | {r['rms_mm'][0]:.2f}, {r['rms_mm'][1]:.2f} |"
                  f" {r['max_mm'][0]:.1f}, {r['max_mm'][1]:.1f} | {100 * r['contact_differs']:.1f} % |", flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
