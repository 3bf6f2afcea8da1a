"""The clip suite: clips that span what users bring, each trained on several seeds, both engines, one table.

    python experiments/clip_suite.py list                                   # the clips and their truths
    python experiments/clip_suite.py make --out suite                       # write the clips (CPU, seconds)
    python experiments/clip_suite.py run --out suite [--only a,b] [--seeds 0,1,2] [--par 5] [OVERRIDE ...]
    python experiments/clip_suite.py table suite [--out suite/table.md]     # the table of existing runs

`SUITE` lists the clips: the built-in examples; synthetic gaits made by `vian_jax.examples.generate`
to cover the space (periods 0.35-1.6 s, duty factors 0.45-0.75, lateral- and diagonal-sequence
walks, trot, pace, slow to fast, a pose estimator's noise, dropouts and swaps), each with its truth;
the dog motion capture's takes through the virtual side camera (`experiments/mocap_clips.py`'s
camera and damage); the two real mouse DeepLabCut files, near side only. The mocap and mouse clips
are read from ``$VIAN_SHARED/data`` (default: beside the clone) and are left out where it is absent;
the clips derived from them are written under OUT, never into the repository.

``run`` trains every clip on every seed (``python -m vian_jax.train`` per job, `par` at a time on the
one GPU, `vian_jax.learn.sweep.run_jobs`), evaluates each policy in MJX and in the C engine, and
writes OUT/table.md and OUT/table.json: per clip its gait, period and duty factors (the truth and
what the reference read), the reference's speed, then per seed the success in MJX and in the C
engine and the failed trials by cause (fell, left the corridor, out of time). Extra arguments are
training overrides given to every job (``ppo.num_timesteps=20000000``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VIAN_SHARED", ROOT.parent / "shared")) / "data"
#: The target every clip's every seed must reach, in both engines.
TARGET = 0.95


@dataclasses.dataclass(frozen=True)
class SuiteClip:
    """One clip of the suite: how it is made, the training overrides that read it, and its truth."""

    name: str
    source: str
    """"built-in", "synthetic", "dog mocap" or "mouse DLC"."""
    gait: str
    overrides: tuple[str, ...]
    """The training command's arguments for the clip (``clip=... mapping=... fps=...``); OUT/ is
    replaced by the suite folder."""
    truth: dict = dataclasses.field(default_factory=dict)
    """period_s, duty_factor (per foot), phase_offsets (touch-down after FR's, cycles), where known."""


def _synthetic_params():
    """name -> (GaitParams, gait): variants of the built-in horse walk and dog trot across the space."""
    from vian_jax.examples.generate import GAITS, Corruption

    horse, dog = GAITS["horse_walk"], GAITS["dog_trot"]
    r = dataclasses.replace
    ls = (0.0, 0.5, 0.75, 0.25)  # lateral sequence: LH, LF, RH, RF a quarter cycle apart (rel. FR)
    ds = (0.0, 0.5, 0.25, 0.75)  # diagonal sequence: LH, RF, RH, LF
    return {
        # a large animal's slow, long-stance walk (the kind that failed: period 1.4 s, duty 0.59-0.66)
        "slow_walk_ls": (r(horse, name="slow_walk_ls", period_s=1.4, stride_length_m=1.3, duration_s=8.4,
                           duty_factor=(0.66, 0.66, 0.59, 0.59), corruption=r(horse.corruption, seed=11)),
                         "lateral-sequence walk"),
        "slowest_walk_ls": (r(horse, name="slowest_walk_ls", period_s=1.6, stride_length_m=1.2, duration_s=9.6,
                              duty_factor=(0.75, 0.75, 0.72, 0.72), corruption=r(horse.corruption, seed=12)),
                            "lateral-sequence walk"),
        "walk_ds": (r(dog, name="walk_ds", gait="diagonal-sequence walk", period_s=0.9, stride_length_m=0.7,
                      duration_s=5.4, duty_factor=(0.62, 0.62, 0.60, 0.60), phase_offsets=ds,
                      swing_height_m=(0.06, 0.06, 0.05, 0.05), corruption=r(dog.corruption, seed=13)),
                    "diagonal-sequence walk"),
        "dog_walk_ls": (r(dog, name="dog_walk_ls", gait="lateral-sequence walk", period_s=0.75, stride_length_m=0.6,
                          duration_s=4.5, duty_factor=(0.65, 0.65, 0.63, 0.63), phase_offsets=ls,
                          corruption=r(dog.corruption, seed=14)),
                        "lateral-sequence walk"),
        "fast_trot": (r(dog, name="fast_trot", period_s=0.35, stride_length_m=1.0, duration_s=3.0,
                        duty_factor=(0.45, 0.45, 0.43, 0.43), corruption=r(dog.corruption, seed=15)),
                      "trot"),
        "pace": (r(dog, name="pace", gait="pace", period_s=0.5, stride_length_m=0.9, duration_s=3.5,
                   duty_factor=(0.5, 0.5, 0.5, 0.5), phase_offsets=(0.0, 0.5, 0.0, 0.5),
                   corruption=r(dog.corruption, seed=16)),
                 "pace"),
        # the horse walk through a worse pose estimator: more noise, longer dropouts, more swaps
        "noisy_walk": (r(horse, name="noisy_walk", corruption=Corruption(noise_px=4.0, n_occlusions=24, max_occlusion=5,
                                                                          crossing_px=16.0, n_swaps=6, seed=17)),
                       "lateral-sequence walk"),
    }


#: The dog mocap takes (``SHARED/dog_mocap``) of the suite: name -> take.
#: (dog_pace_joint_pos.txt and dog_trot_joint_pos.txt have fewer than two touch-downs per foot in their
#: steady segment: `vian_jax.examples.mocap` refuses them.)
MOCAP_TAKES = {f"dog_walk0{i}": f"dog_walk0{i}_joint_pos.txt" for i in range(7)}
#: The real mouse files (``SHARED/real_dlc``): near side only, the paws mapped as the left feet.
MOUSE = {m: f"PCCD3_{m}_25mm_run3-6DLC_resnet50_SIMINewOct24shuffle1_200000.csv" for m in ("Mouse15", "Mouse17")}
MOUSE_MAPPING = ("mapping.head=Nose", "mapping.rump=Tail base", "mapping.FL=Front paw tao", "mapping.RL=Hind paw tao")


def suite(shared: Path = SHARED) -> list[SuiteClip]:
    """The suite's clips; the mocap and mouse ones only where `shared` has their data."""
    from vian_jax.examples import DATA_DIR
    from vian_jax.examples.generate import FEET, GAITS

    def truth(p) -> dict:
        return {"period_s": p.period_s, "duty_factor": dict(zip(FEET, p.duty_factor)),
                "phase_offsets": dict(zip(FEET, p.phase_offsets))}

    out = [SuiteClip("horse_walk", "built-in", GAITS["horse_walk"].gait, ("gait=horse",), truth(GAITS["horse_walk"])),
           SuiteClip("dog_trot", "built-in", GAITS["dog_trot"].gait, ("gait=dog",), truth(GAITS["dog_trot"]))]
    assert (DATA_DIR / "horse_walk.csv").is_file()
    for name, (p, gait) in _synthetic_params().items():
        out.append(SuiteClip(name, "synthetic", gait, (f"clip=OUT/clips/{name}.csv",), truth(p)))
    if (shared / "dog_mocap").is_dir():
        for name in MOCAP_TAKES:
            out.append(SuiteClip(name, "dog mocap", "(from the mocap)", (f"clip=OUT/clips/{name}.csv", "mapping=vian")))
    if (shared / "real_dlc").is_dir():
        for name, file in MOUSE.items():
            out.append(SuiteClip(name, "mouse DLC", "(near side)", (f"clip={shared / 'real_dlc' / file}", "fps=100",
                                                                    *MOUSE_MAPPING)))
    return out


def make(out: Path, shared: Path = SHARED) -> list[SuiteClip]:
    """Writes the synthetic and mocap clips to OUT/clips (with their truths) and OUT/clips.json."""
    from vian_jax.examples.generate import simulate_gait, write_clip

    clips_dir = out / "clips"
    clips_dir.mkdir(parents=True, exist_ok=True)
    for name, (p, _) in _synthetic_params().items():
        write_clip(simulate_gait(p, [f"variant of the built-in {'horse walk' if p.animal == 'horse' else 'dog trot'}"]),
                   clips_dir / f"{name}.csv")
    clips = suite(shared)
    if (shared / "dog_mocap").is_dir():
        sys.path.insert(0, str(ROOT / "experiments"))
        from mocap_clips import CAMERA, DAMAGE

        from vian_jax.examples.damage import damage, load_scene

        for i, (name, take) in enumerate(MOCAP_TAKES.items()):
            scene = load_scene(shared / "dog_mocap" / take)
            clip = damage(scene, dataclasses.replace(scene.camera, **CAMERA), dataclasses.replace(DAMAGE, seed=100 + i))
            path = clip.write(clips_dir / f"{name}.csv")
            t = json.loads(path.with_suffix(".truth.json").read_text())
            j = next(k for k, c in enumerate(clips) if c.name == name)
            gait = "footfall " + " -> ".join(t["footfall_beats"]) if t.get("footfall_beats") else clips[j].gait
            clips[j] = dataclasses.replace(clips[j], gait=gait,
                                           truth={k: t[k] for k in ("period_s", "duty_factor", "phase_offsets") if k in t})
    (out / "clips.json").write_text(json.dumps([dataclasses.asdict(c) for c in clips], indent=1))
    return clips


def _overrides(clip: SuiteClip, out: Path) -> list[str]:
    return [o.replace("=OUT/", f"={out}/") for o in clip.overrides]


def run(out: Path, clips: list[SuiteClip], seeds: list[int], par: int, extra: list[str]) -> Path:
    """Trains every clip on every seed, evaluates both engines, writes the table; returns its path."""
    from vian_jax.learn import sweep

    jobs = [sweep.Job(overrides=[*_overrides(c, out), f"seed={s}", *extra], run_dir=out / "runs" / f"{c.name}_seed-{s}",
                      log=out / "logs" / f"{c.name}_seed-{s}.log")
            for c in clips for s in seeds]
    try:
        sweep.run_jobs(jobs, par=par, c_engine=True)
    except sweep.SweepStopped as stopped:  # every job it started has ended: the table of those that finished
        md = write_table(out, clips)
        print(f"[vian_jax] interrupted: suite stopped by {stopped}; {md} (continue a run with resume=RUN_DIR)",
              file=sys.stderr, flush=True)
        raise SystemExit(128 + stopped.signum) from None
    return write_table(out, clips)


def _eval(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _read(run_dir: Path) -> dict:
    """What the table reads of one run: both engines' success and failures, the reference's figures."""
    import numpy as np

    rec: dict = {"seed": None}
    for key, file in (("mjx", "eval.json"), ("c_engine", "eval_engine-mujoco.json")):
        r = _eval(run_dir / file)
        rec[key] = None if r is None else {"success": r.get("success_rate"), "failures": r.get("failures"),
                                           "speed": r.get("mean_speed")}
    ref = run_dir / "reference.npz"
    if ref.is_file():
        from vian_jax.motion.reference import gait_summary, load_reference

        reference = load_reference(ref)
        stance = np.asarray(reference.contact) > 0.5
        rec["ref_speed"] = float(-np.asarray(reference.foot_vel)[..., 0][stance].mean()) if stance.any() else None
        rec["period"] = float(reference.period)
        try:
            rec["duty"] = [round(float(x), 2) for x in gait_summary(reference).duty]
        except (ValueError, AttributeError):
            rec["duty"] = None
    failed = run_dir / "FAILED"
    if failed.is_file():
        rec["failed"] = failed.read_text().strip().splitlines()[-1][:160]
    return rec


def _failures(f: dict | None) -> str:
    if not f:
        return ""
    short = {"fell": "fell", "left_corridor": "left", "out_of_time": "time"}
    return ",".join(f"{short[k]} {v}" for k, v in f.items() if v)


def _at_target(row: dict) -> bool:
    """Whether every seed of a table row reached TARGET in MJX and in the C engine."""
    return all(r.get(k) and (r[k].get("success") or 0) >= TARGET for r in row["runs"].values() for k in ("mjx", "c_engine"))


def write_table(out: Path, clips: list[SuiteClip]) -> Path:
    """OUT/table.md and OUT/table.json from the run folders OUT/runs/<clip>_seed-<s>."""
    rows = []
    for c in clips:
        seeds = sorted((out / "runs").glob(f"{c.name}_seed-*"), key=lambda p: int(p.name.rsplit("-", 1)[1]))
        runs = {int(p.name.rsplit("-", 1)[1]): _read(p) for p in seeds}
        if runs:
            rows.append({"clip": dataclasses.asdict(c), "runs": runs})
    lines = [f"| clip | source | gait | period s (truth / read) | duty factors read (FR FL RR RL) | reference speed m/s |"
             f" per seed: MJX / C engine success (failures) | all >= {TARGET} |", "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        c, runs = row["clip"], row["runs"]
        first = next(iter(runs.values()))
        truth_p = c["truth"].get("period_s")
        period = f"{truth_p:.3f}" if truth_p else "-"
        period += f" / {first['period']:.3f}" if first.get("period") else " / -"
        duty = " ".join(f"{x:.2f}" for x in first["duty"]) if first.get("duty") else "-"
        speed = f"{first['ref_speed']:.2f}" if first.get("ref_speed") else "-"
        cells = []
        for s, r in runs.items():
            parts = []
            for key in ("mjx", "c_engine"):
                e = r.get(key)
                if e is None or e.get("success") is None:
                    parts.append("-")
                    continue
                fail = _failures(e.get("failures"))
                parts.append(f"{e['success']:.2f}" + (f" ({fail})" if fail else ""))
            cells.append(f"{s}: {' / '.join(parts)}" + (f" FAILED: {r['failed']}" if r.get("failed") else ""))
        lines.append(f"| {c['name']} | {c['source']} | {c['gait']} | {period} | {duty} | {speed} | {'; '.join(cells)} |"
                     f" {'yes' if _at_target(row) else 'no'} |")
    passed = sum(_at_target(row) for row in rows)
    lines += ["", f"{passed} of {len(rows)} clips at {TARGET} or better on every seed in both engines."]
    md = out / "table.md"
    md.write_text("\n".join(lines) + "\n")
    (out / "table.json").write_text(json.dumps(rows, indent=1))
    print("\n".join(lines))
    return md


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="the clips and their truths")
    m = sub.add_parser("make", help="write the clips to OUT/clips")
    m.add_argument("--out", type=Path, required=True)
    r = sub.add_parser("run", help="make, train every clip on every seed, evaluate both engines, write the table")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--only", default="", help="comma-separated clip names (default: all)")
    r.add_argument("--seeds", default="0,1,2")
    r.add_argument("--par", type=int, default=5, help="trainings at once on the GPU")
    r.add_argument("overrides", nargs="*", help="training overrides for every job")
    t = sub.add_parser("table", help="the table of existing runs")
    t.add_argument("out", type=Path)
    args = ap.parse_args(argv)
    if args.command == "list":
        for c in suite():
            print(f"{c.name:18s} {c.source:10s} {c.gait:26s} {' '.join(c.overrides)}  truth {json.dumps(c.truth)}")
        return 0
    if args.command == "make":
        clips = make(args.out)
        print(f"[vian_jax] {len(clips)} clips: {args.out / 'clips.json'}")
        return 0
    if args.command == "table":
        clips = [SuiteClip(**c) for c in json.loads((args.out / "clips.json").read_text())]
        write_table(args.out, clips)
        return 0
    clips = make(args.out)
    names = [n for n in args.only.split(",") if n]
    unknown = sorted(set(names) - {c.name for c in clips})
    if unknown:
        ap.error(f"--only: unknown clips {unknown}; the suite has {[c.name for c in clips]}")
    chosen = [c for c in clips if not names or c.name in names]
    md = run(args.out, chosen, [int(s) for s in args.seeds.split(",")], args.par, args.overrides)
    rows = json.loads((args.out / "table.json").read_text())
    bad = [row["clip"]["name"] for row in rows if not _at_target(row)]
    print(f"[vian_jax] suite: {md}; " + (f"below {TARGET} on some seed: {', '.join(bad)}" if bad else f"every clip at {TARGET} or better"))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
