"""Benchmark: wall time and peak memory of ``python -m vian_jax.reference`` against clip length.

For each length (default 1,000, 10,000 and 100,000 frames) the script writes a generated
DeepLabCut CSV of a steady walk (the built-in horse walk of ``vian_jax.examples.generate``, filmed at
60 fps, made as long as asked, with its occlusions and left/right swaps scaled to the length), then
runs the reference CLI on it in a fresh process and reads that process's wall time and peak
resident memory (``os.wait4``); the left/right swap repair is also timed alone on the written
tracks. With ``--period measured`` (default) the CLI measures the period itself; when it refuses the clip's period the run is repeated with ``--period`` set to the
generator's period, and the row says so. ``--period given`` always passes it.

    python experiments/bench_reference_scaling.py --out runs/bench_reference_scaling.json

Prints a table; writes JSON (machine, versions, command, one row per length) to --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vian_jax.examples import generate
from vian_jax.motion.keypoints import fix_pair_swaps, write_dlc_csv
from vian_jax.motion.keypoints.mapping import BUILTIN_MAPPINGS, FEET

FPS = 60.0


def walk_params(frames: int) -> generate.GaitParams:
    """The built-in horse walk at 60 fps, ``frames`` long, with tracking errors at the built-in clip's rate."""
    base = generate.GAITS["horse_walk"]
    per_frame = 1.0 / (base.fps * base.duration_s)
    corr = dataclasses.replace(
        base.corruption,
        n_occlusions=max(1, round(base.corruption.n_occlusions * per_frame * frames)),
        n_swaps=max(1, round(base.corruption.n_swaps * per_frame * frames)),
    )
    return dataclasses.replace(base, fps=FPS, duration_s=frames / FPS, corruption=corr)


def write_walk(path: Path, frames: int) -> tuple[Path, float, float]:
    """Write the walk of ``frames`` frames as a DeepLabCut CSV; returns (path, period [s], swap repair [s]).

    The last is the time :func:`fix_pair_swaps` takes on the clip's tracks as written (both foot pairs).
    """
    p = walk_params(frames)
    world, _, _ = generate.gait_kinematics(p)
    clean = generate.project(world, p.camera, p.facing, p.fps)
    xy, lik, _ = generate.corrupt(clean, world, p.corruption)
    write_dlc_csv(path, xy[:frames], lik[:frames], generate.BODYPARTS, fps=p.fps, image_size=p.camera.image_size)
    feet = [generate.BODYPARTS.index(BUILTIN_MAPPINGS["vian"][f][0]) for f in FEET]
    t0 = time.perf_counter()
    fix_pair_swaps(xy[:frames, feet], [(0, 1), (2, 3)], min_px=10.0)
    return path, p.period_s, time.perf_counter() - t0


def run_cli(args: list[str]) -> dict:
    """Run ``python -m vian_jax.reference ARGS`` in a fresh process: exit status, wall time, peak RSS, output."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "vian_jax.reference", *args], stdout=out, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own resource usage
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return {"rc": proc.returncode, "wall_s": wall, "peak_rss_mib": usage.ru_maxrss / 1024,
                "stdout": out.read().strip().splitlines()[-3:], "stderr": err.read().strip().splitlines()[-2:]}


def measure(frames: int, workdir: Path, period: str) -> dict:
    """One row: write the clip, run the CLI (repeating with the given period if refused and allowed)."""
    t0 = time.perf_counter()
    csv, period_s, swaps_s = write_walk(workdir / f"walk_{frames}.csv", frames)
    gen_s = time.perf_counter() - t0 - swaps_s
    npz = str(workdir / f"walk_{frames}.npz")
    row = {"frames": frames, "fps": FPS, "period_s": period_s, "generate_s": gen_s, "fix_pair_swaps_s": swaps_s}
    if period == "given":
        res, row["period"] = run_cli([str(csv), "--out", npz, "--period", repr(period_s)]), "given"
    else:
        res, row["period"] = run_cli([str(csv), "--out", npz]), "measured"
        if res["rc"] == 1 and "period" in " ".join(res["stderr"]).lower():
            row["refused"] = res["stderr"][-1]
            res = run_cli([str(csv), "--out", npz, "--period", repr(period_s)])
            row["period"] = "given (measured refused)"
    row.update(res)
    return row


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="JSON output path")
    ap.add_argument("--frames", default="1000,10000,100000", help="comma-separated clip lengths [frames]")
    ap.add_argument("--period", choices=("measured", "given"), default="measured",
                    help="let the CLI measure the period (repeat with it given if refused), or always give it")
    ap.add_argument("--workdir", default=None, help="where the clips go (default: a temporary folder)")
    args = ap.parse_args(argv)

    import jax
    import scipy

    report = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "command": "python " + " ".join([sys.argv[0]] + (argv if argv is not None else sys.argv[1:])),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores, {platform.platform()}",
        "load_average": os.getloadavg(),
        "versions": {"python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__,
                     "scipy": scipy.__version__},
        "rows": [],
    }
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(args.workdir or tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        for frames in (int(v) for v in args.frames.split(",")):
            row = measure(frames, workdir, args.period)
            report["rows"].append(row)
            state = "ok" if row["rc"] == 0 else f"exit {row['rc']}: {' '.join(row['stderr'])}"
            print(f"{frames:>8} frames: {row['wall_s']:7.1f} s, peak RSS {row['peak_rss_mib']:7.0f} MiB, "
                  f"period {row['period']}, {state}", flush=True)
    report["load_average_after"] = os.getloadavg()
    print(f"\n| frames | minutes at {FPS:g} fps | period | wall [s] | peak RSS [MiB] | exit "
          "| fix_pair_swaps alone [s] |")
    print("|---|---|---|---|---|---|---|")
    for r in report["rows"]:
        print(f"| {r['frames']:,} | {r['frames'] / FPS / 60:.1f} | {r['period']} | {r['wall_s']:.1f} | "
              f"{r['peak_rss_mib']:.0f} | {r['rc']} | {r['fix_pair_swaps_s']:.2f} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(f"wrote {out}")
    return report


if __name__ == "__main__":
    main()
