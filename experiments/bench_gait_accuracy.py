"""Gait-analysis accuracy on real dog motion capture (and the built-in gaits) under tracking damage.

    python experiments/bench_gait_accuracy.py                       # every take, every setting
    python experiments/bench_gait_accuracy.py --takes dog_walk04 --settings clean,all --no-docs

Each dog mocap take of ``$VIAN_SHARED/data/dog_mocap``, docs/data.md whose steady segment
(`vian_jax.examples.damage.steady_segment`) holds at least 3 gait cycles by the 3D ground truth,
and the built-in gaits ``horse_walk`` and ``dog_trot``, is filmed by a virtual side-view camera and
damaged with each named setting of `vian_jax.examples.damage.PRESETS` (clean projection, noise,
occlusions, swaps, sparse labelling, panning camera, all together). The clip is written as a user
would bring it and run through the pipeline as a user would: ``load_keypoints`` -> ``body_frame``
-> ``reference.build_reference(..., return_details=True)`` -> ``gait_summary``. Scores against the
3D truth: period error [%], duty-factor error per foot, touch-down phase error per foot (circular,
in cycles, relative to FR's touch-down as ``gait_summary`` defines phases), and refusals with their
message. Targets: period within 2 %, duty factor within 0.05, phase within 0.03 cycle, no refusal.

Writes ``experiments/data/gait_accuracy.json`` and ``docs/gait_accuracy.md`` (unless ``--no-docs``; other paths
with ``--json`` / ``--md``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: The dog motion capture (docs/data.md): VIAN_SHARED/data/dog_mocap, by default beside the clone.
MOCAP = Path(os.environ.get("VIAN_SHARED", ROOT.parent / "shared")) / "data" / "dog_mocap"
DATE = "2026-12-17"
#: Targets of the gait analysis on damaged tracks (docs/gait_accuracy.md).
TARGETS = {"period_pct": 2.0, "duty": 0.05, "phase": 0.03}
MIN_CYCLES = 3.0
#: The same benchmark before contact was decided frame by frame (the speed rule on the folded cycle;
#: commit ceaa295, 2026-12-17, same machine): clips meeting each target, of 90 measured.
BEFORE = {"commit": "ceaa295", "period": 89, "duty": 9, "phase": 38, "all": 5, "refused": 1,
          "bias_mocap": 0.042, "bias_builtin": 0.074, "worst_duty": 0.075, "worst_phase": 0.037}
BUILTIN = ("horse_walk", "dog_trot")


def qualify_takes(mocap_dir: Path) -> tuple[list[dict], list[dict]]:
    """Mocap takes with >= MIN_CYCLES cycles in their steady segment, and the others with the reason."""
    from vian_jax.examples.damage import steady_segment
    from vian_jax.examples.mocap import load_dog_mocap, mocap_truth

    ok, rejected = [], []
    for path in sorted(mocap_dir.glob("dog_*_joint_pos.txt")):
        m = load_dog_mocap(path)
        a, b = steady_segment(m)
        row = {"take": path.name, "frames_total": int(m.shape[0]), "segment": [a, b]}
        try:
            t = mocap_truth(m, frames=(a, b))
        except Exception as e:  # too short a segment for two touchdowns per foot
            rejected.append({**row, "reason": f"the longest steady stretch, frames {a}..{b} ({(b - a) / 60:.2f} s), "
                             f"is too short to measure ({e}); {_travel(m)}"})
            continue
        row.update(n_cycles=round(t["n_cycles"], 2), period_s=round(t["period_s"], 4), speed_m_s=round(t["speed_m_s"], 2),
                   stride_cv=round(t["stride_cv"], 3), beats=" -> ".join(_beats(t)),
                   duty_rule_gap=round(_duty_rule_gap(m[a:b], t), 3), gamma_rule_err=_gamma_rule_bias(m[a:b], t))
        if t["n_cycles"] >= MIN_CYCLES:
            ok.append(row)
        else:
            rejected.append({**row, "reason": f"steady segment {a}..{b} holds {t['n_cycles']:.1f} cycles < {MIN_CYCLES:g}"})
    return ok, rejected


def _travel(m: np.ndarray, fps: float = 60.0) -> str:
    """How much of a take the dog travels (pelvis >= 0.4 m/s over 0.5 s) and how far it turns meanwhile."""
    from scipy.ndimage import uniform_filter1d

    from vian_jax.examples.mocap import PELVIS

    v = uniform_filter1d(np.gradient(m[:, PELVIS][:, [0, 2]], axis=0) * fps, int(fps / 2) | 1, axis=0, mode="nearest")
    moving = np.linalg.norm(v, axis=1) >= 0.4
    if not moving.any():
        return "the dog never travels at 0.4 m/s"
    turn = np.degrees(np.ptp(np.unwrap(np.arctan2(v[moving, 0], v[moving, 1]))))
    return f"the take is a {m.shape[0] / fps:.1f} s excerpt" if moving.all() and m.shape[0] < 2 * fps else (
        f"the dog travels {moving.mean():.0%} of the take and turns through {turn:.0f} deg while it does")


def _duty_rule_gap(m: np.ndarray, truth: dict, margin_m: float = 0.02) -> float:
    """How much the truth's duty factors depend on its stance rule: the largest difference over feet
    between `mocap_truth`'s (toe speed) and stance as "toe within `margin_m` of its lowest 5 %"."""
    from vian_jax.examples.mocap import TOE_MARKERS

    gaps = []
    for f, k in TOE_MARKERS.items():
        y = m[:, k, 1]
        gaps.append(abs(float((y < np.percentile(y, 5) + margin_m).mean()) - truth["duty_factor"][f]))
    return max(gaps)


def _gamma_rule_bias(m: np.ndarray, truth: dict) -> dict:
    """The paper's contact rule (`reference.contact_from_height`, default gamma) on the 3D toe heights
    of the segment, minus the truth: duty factor and touch-down phase (after FR's, circular) per foot.
    The rule's own bias, before any camera."""
    from vian_jax.examples.mocap import stance_figures, TOE_MARKERS
    from vian_jax.motion.reference import contact_from_height

    d, _ = contact_from_height(np.stack([m[:, TOE_MARKERS[f], 1] for f in TOE_MARKERS], axis=1))
    g = stance_figures({f: d[:, i] > 0.5 for i, f in enumerate(TOE_MARKERS)})
    return {
        "duty": {f: round(g["duty_factor"][f] - truth["duty_factor"][f], 3) for f in TOE_MARKERS},
        "phase": {f: round(float(_circ(g["phase_offsets"][f] - truth["phase_offsets"][f])), 3) for f in TOE_MARKERS},
    }


def _beats(truth: dict) -> list[str]:
    from vian_jax.motion.reference import footfall_order

    return list(footfall_order(np.array([truth["phase_offsets"][f] for f in ("FR", "FL", "RR", "RL")])))


def _circ(d: np.ndarray) -> np.ndarray:
    """Signed circular difference in cycles, in [-0.5, 0.5)."""
    return (np.asarray(d) + 0.5) % 1.0 - 0.5


def run_case(job: tuple[str, str, int, str, float | None]) -> dict:
    """One source under one setting: film, write, read back, build the reference, score."""
    from vian_jax.examples.damage import damage, load_scene, preset
    from vian_jax.motion import reference as R
    from vian_jax.motion.keypoints import body_frame, load_keypoints

    source, setting, seed, tmp, fps = job
    feet = R.FOOT_NAMES
    name = Path(source).name.removesuffix("_joint_pos.txt")
    scene = load_scene(source)
    camera, dmg = preset(setting, scene, seed=seed)
    clip = damage(scene, camera, dmg, fps=fps)
    path = clip.write(Path(tmp) / f"{name}_{setting}.csv")
    truth = clip.truth
    row = {
        "clip": name,
        "setting": setting,
        "frames": truth["frames"] if "frames" in truth else [0, truth["n_frames"]],
        "rows": int(len(clip.frames)),
        "fps": clip.fps,
        "truth": {
            "period_s": truth["period_s"],
            "n_cycles": truth["n_cycles"],
            "duty_factor": truth["duty_factor"],
            "phase_offsets": truth["phase_offsets"],
            "footfall": truth["footfall_beats"],
            "stride_cv": truth.get("stride_cv"),
        },
        "occluded_fraction": clip.settings["tracking"]["occluded_fraction"],
    }
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            kp = load_keypoints(path)
            body_frame(kp)  # the step build_reference takes; a failure here is a refusal too
            ref, details = R.build_reference(kp, return_details=True)
            g = R.gait_summary(ref)
        except Exception as e:  # every refusal is recorded with its message
            row.update(refused=f"{type(e).__name__}: {e}".replace(str(path), path.name))
            g = None
    row["seconds"] = round(time.perf_counter() - t0, 2)
    row["warnings"] = sorted({str(w.message).replace(str(path), path.name) for w in caught})
    if g is None:
        row["pass"] = False
        return row
    true_duty = np.array([truth["duty_factor"][f] for f in feet])
    true_off = np.array([truth["phase_offsets"][f] for f in feet])
    off = np.mod(g.touchdown - g.touchdown[0], 1.0)
    period_pct = 100.0 * (g.period - truth["period_s"]) / truth["period_s"]
    duty_err = g.duty - true_duty
    phase_err = _circ(off - true_off)
    row.update(
        refused=None,
        period_s=float(g.period),
        period_err_pct=float(period_pct),
        duty=dict(zip(feet, map(float, g.duty))),
        duty_err=dict(zip(feet, map(float, duty_err))),
        phase_offsets=dict(zip(feet, map(float, off))),
        phase_err=dict(zip(feet, map(float, phase_err))),
        footfall=list(g.order),
        interval_cv=float(details.period.interval_cv),
    )
    row["pass"] = bool(
        abs(period_pct) <= TARGETS["period_pct"]
        and np.nanmax(np.abs(duty_err)) <= TARGETS["duty"]
        and np.nanmax(np.abs(phase_err)) <= TARGETS["phase"]
    )
    return row


def _versions() -> dict:
    import jax
    import scipy

    import vian_jax

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "vian_jax"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.split()[1::2]
        if dirty:
            commit += " with uncommitted changes to " + ", ".join(dirty)
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "jax": jax.__version__,
        "vian_jax": getattr(vian_jax, "__version__", "?"),
        "commit": commit,
    }


def _fmt_feet(d: dict | None, sign: bool = True) -> str:
    if d is None:
        return "-"
    return " / ".join((f"{v:+.2f}" if sign else f"{v:.2f}") if np.isfinite(v) else "nan" for v in d.values())


def markdown(result: dict) -> str:
    """The results as docs/gait_accuracy.md."""
    rows, meta = result["rows"], result["meta"]
    tg = TARGETS
    out = [
        "# Gait-analysis accuracy on real motion",
        "",
        f"Measured {DATE} on the {meta['machine']} (CPU), Python {meta['versions']['python']}, NumPy "
        f"{meta['versions']['numpy']}, SciPy {meta['versions']['scipy']}, JAX {meta['versions']['jax']}, "
        f"commit {meta['versions']['commit']}, in {meta['seconds']:.0f} s:",
        "",
        "```bash",
        meta["command"],
        "```",
        "",
        "Each clip is filmed from its 3D ground truth by `vian_jax.examples.damage` (a virtual side-view camera",
        "and the damage of a pose estimator), written as a DeepLabCut file, and run through the pipeline as a",
        "user would (`load_keypoints` -> `body_frame` -> `build_reference` -> `gait_summary`, contact by the default speed rule). Errors are",
        "measured minus true, against the 3D truth (`vian_jax.examples.mocap.mocap_truth`: stance while a toe's",
        "forward speed is below 0.3 of the pelvis's; the built-in gaits: the generator's parameters). Phase:",
        "touch-down after FR's, in cycles, circular. Per-foot columns are FR / FL / RR / RL.",
        "",
        "Your own camera and damage: `python -m vian_jax.examples.damage TAKE_OR_GAIT --out clip.csv --noise 2 "
        "--occlusion-px 40 --pan follow --yaw 10 --label-every 2 --fps 30` writes the clip, its sidecar and "
        "`clip.truth.json`; `--preset NAME` starts from a setting below.",
        "",
        f"Targets: period within {tg['period_pct']:g} %, duty factor within {tg['duty']:g}, touch-down phase within "
        f"{tg['phase']:g} cycle, no refusal on a clip with >= {MIN_CYCLES:g} cycles.",
        "",
        "## Settings (`vian_jax.examples.damage.PRESETS`, seed 0)",
        "",
        "| setting | camera | damage |",
        "|---|---|---|",
    ]
    for name, (cam, dmg) in result["presets"].items():
        cam_s = ", ".join(f"{k}={v}" for k, v in cam.items()) or "track (moving alongside)"
        dmg_s = ", ".join(f"{k}={v}" for k, v in dmg.items() if k != "seed" and v != result["damage_defaults"][k]) or "none"
        out.append(f"| {name} | {cam_s} | {dmg_s} |")
    done = [r for r in rows if not r["refused"]]
    moc = [r for r in done if r["clip"] not in BUILTIN]
    bui = [r for r in done if r["clip"] in BUILTIN]

    def count(rs, key, lim):
        return sum(max(abs(v) for v in r[key].values()) <= lim for r in rs)

    def bias(rs):
        return float(np.mean([v for r in rs for v in r["duty_err"].values()])) if rs else float("nan")

    def worst(rs, key):
        return float(np.median([max(abs(v) for v in r[key].values()) for r in rs])) if rs else float("nan")

    b = BEFORE
    out += [
        "", "## Before and after", "",
        f"Before: the speed rule on the folded cycle (commit {b['commit']}). After: contact decided frame by frame on "
        "the clip before the fold (`reference.ground_speed_score`, `stance_times`; docs/reference.md, step 6).", "",
        "| figure | before | after |", "|---|---|---|",
        f"| period within {tg['period_pct']:g} % | {b['period']} | {sum(abs(r['period_err_pct']) <= tg['period_pct'] for r in done)} |",
        f"| duty factor within {tg['duty']:g} | {b['duty']} | {count(done, 'duty_err', tg['duty'])} |",
        f"| touch-down phase within {tg['phase']:g} cycle | {b['phase']} | {count(done, 'phase_err', tg['phase'])} |",
        f"| every target | {b['all']} | {sum(r['pass'] for r in rows)} |",
        f"| refused | {b['refused']} | {len(rows) - len(done)} |",
        f"| duty-factor bias, mocap clips | {b['bias_mocap']:+.3f} | {bias(moc):+.3f} |",
        f"| duty-factor bias, built-in clips | {b['bias_builtin']:+.3f} | {bias(bui):+.3f} |",
        f"| median worst-foot duty error | {b['worst_duty']:.3f} | {worst(done, 'duty_err'):.3f} |",
        f"| median worst-foot phase error | {b['worst_phase']:.3f} | {worst(done, 'phase_err'):.3f} |",
        "",
        "What limits the misses:",
        "",
        "- Built-in clips: the generator's feet stand exactly still and start and end each swing at zero speed "
        "(a cosine profile), so any speed threshold counts the swing's slow ends as stance. At 0.3 of the body "
        "speed that is (1 - d) acos(1 - 0.3 (1 - d)) / pi of the cycle: +0.10 for dog_trot (d = 0.45), +0.06 for "
        "horse_walk (d = 0.63). The mocap truth uses the same threshold as the rule, so there it cancels; it is "
        "left uncorrected (the two truths define stance differently). On horse_walk, filmed at 30 fps, the 5-frame velocity fit "
        "(0.16 cycle) shortens the stance by about 0.04 and hides most of it (tests/test_reference.py compares both "
        "built-ins with the rule applied to their clean 3D feet).",
        "- The \"all\" setting (panning camera, 2 px noise, far-side occlusions, swaps and sparse labelling "
        "together): strides whose touch-down or lift-off is unseen are left out, and swaps inside a stance still "
        "move a touch-down; most of the remaining duty and phase misses are there.",
        "- Phase at a run (period 26-27 frames at 60 fps): 0.03 cycle is 0.8 frame, and the truth's touch-downs "
        "are whole frames (the first frame below the threshold), half a frame late on average per foot.",
    ]
    out += ["", "## Summary", "", "| setting | clips | refused | period ok | duty ok | phase ok | all targets |", "|---|---|---|---|---|---|---|"]
    for s in result["settings"]:
        rs = [r for r in rows if r["setting"] == s]
        done = [r for r in rs if not r["refused"]]
        pk = sum(abs(r["period_err_pct"]) <= tg["period_pct"] for r in done)
        dk = sum(max(abs(v) for v in r["duty_err"].values()) <= tg["duty"] for r in done)
        fk = sum(max(abs(v) for v in r["phase_err"].values()) <= tg["phase"] for r in done)
        out.append(f"| {s} | {len(rs)} | {len(rs) - len(done)} | {pk} | {dk} | {fk} | {sum(r['pass'] for r in rs)} |")
    out += [
        "",
        "## Every clip",
        "",
        "Far feet occluded: fraction of frames FL / RL (the far side) are occluded. Phase err: FL / RR / RL.",
        "",
        "| clip | setting | cycles | period [s] | far feet occluded | period err | duty err | phase err | footfall (true; found) | result |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        t = r["truth"]
        occ = f"{r['occluded_fraction']['FL']:.2f} / {r['occluded_fraction']['RL']:.2f}"
        if r["refused"]:
            res = "refused: " + r["refused"].replace("|", "/")
            out.append(f"| {r['clip']} | {r['setting']} | {t['n_cycles']:.1f} | {t['period_s']:.3f} | {occ} | - | - | - | "
                       f"{' -> '.join(t['footfall'])} | {res} |")
            continue
        res = "pass" if r["pass"] else "miss"
        out.append(
            f"| {r['clip']} | {r['setting']} | {t['n_cycles']:.1f} | {t['period_s']:.3f} | {occ} | {r['period_err_pct']:+.1f} % | "
            f"{_fmt_feet(r['duty_err'])} | {_fmt_feet({k: v for k, v in r['phase_err'].items() if k != 'FR'})} | "
            f"{' -> '.join(t['footfall'])}; {' -> '.join(r['footfall'])} | {res} |"
        )
    out += ["", "## Mocap takes", "", "Steady segment: `steady_segment` (pelvis speed >= 0.4 m/s, heading within +-30 deg, "
            "speed within a factor 1.3); cycles by the 3D truth.", "",
            "Stride CV: std / mean of every foot's touchdown-to-touchdown intervals (the dog's stride-to-stride "
            "variation). Duty rule gap: the largest difference over feet between the truth's duty factor (toe "
            "speed) and stance taken as \"toe within 2 cm of its lowest 5 %\" (how much the truth itself depends on "
            "its stance rule).", "",
            "Gamma rule on 3D: the paper's contact rule (`contact_from_height`, gamma 0.1) applied to the segment's "
            "3D toe heights, minus the truth: duty factor (FR / FL / RR / RL) and touch-down phase (FL / RR / RL): "
            "the rule's bias before any camera.", "",
            "| take | frames | segment | cycles | period [s] | speed [m/s] | stride CV | duty rule gap | gamma rule on 3D: duty | phase | footfall | used |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for tk in result["takes"]["used"]:
        out.append(f"| {tk['take']} | {tk['frames_total']} | {tk['segment'][0]}..{tk['segment'][1]} | {tk['n_cycles']} | "
                   f"{tk['period_s']} | {tk['speed_m_s']} | {tk['stride_cv']} | {tk['duty_rule_gap']} | "
                   f"{_fmt_feet(tk['gamma_rule_err']['duty'])} | "
                   f"{_fmt_feet({k: v for k, v in tk['gamma_rule_err']['phase'].items() if k != 'FR'})} | {tk['beats']} | yes |")
    for tk in result["takes"]["rejected"]:
        out.append(f"| {tk['take']} | {tk['frames_total']} | {tk['segment'][0]}..{tk['segment'][1]} | "
                   f"{tk.get('n_cycles', '-')} | {tk.get('period_s', '-')} | {tk.get('speed_m_s', '-')} | "
                   f"{tk.get('stride_cv', '-')} | {tk.get('duty_rule_gap', '-')} | - | - | "
                   f"{tk.get('beats', '-')} | no: {tk['reason']} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    import dataclasses

    from vian_jax.examples.damage import Damage, PRESETS

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mocap", type=Path, default=MOCAP, help="folder of dog_*_joint_pos.txt")
    ap.add_argument("--takes", help="comma-separated take or built-in names to run (default: all that qualify + built-ins)")
    ap.add_argument("--settings", default=",".join(PRESETS), help="comma-separated presets")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fps", type=float, help="film every clip at this frame rate (default: the source's, 60 or 30)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (the CPU is shared: keep it small)")
    ap.add_argument("--json", type=Path, default=ROOT / "experiments" / "data" / "gait_accuracy.json")
    ap.add_argument("--md", type=Path, default=ROOT / "docs" / "gait_accuracy.md")
    ap.add_argument("--no-docs", action="store_true", help="print only; write neither file")
    ap.add_argument("--machine", default="2-core CPU machine")
    ap.add_argument("--from-json", type=Path, help="only rewrite --md from the results of an earlier run")
    args = ap.parse_args(argv)
    if args.from_json:
        args.md.write_text(markdown(json.loads(args.from_json.read_text())))
        print(f"wrote {args.md} from {args.from_json}")
        return 0
    settings = [s for s in args.settings.split(",") if s]
    bad = [s for s in settings if s not in PRESETS]
    if bad:
        ap.error(f"unknown settings {bad}; expected some of {list(PRESETS)}")
    t_start = time.perf_counter()
    used, rejected = qualify_takes(args.mocap) if args.mocap.is_dir() else ([], [])
    if not args.mocap.is_dir():
        print(f"note: {args.mocap} not found; built-in clips only", file=sys.stderr)
    sources = [str(args.mocap / tk["take"]) for tk in used] + list(BUILTIN)
    if args.takes:
        want = set(args.takes.split(","))
        sources = [s for s in sources if Path(s).name.removesuffix("_joint_pos.txt") in want]
        if not sources:
            ap.error(f"--takes {args.takes}: none of these qualify; see the take list")
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(s, st, args.seed, tmp, args.fps) for s in sources for st in settings]
        if args.jobs > 1:
            with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
                rows = pool.map(run_case, jobs, chunksize=1)
        else:
            rows = []
            for j in jobs:
                rows.append(run_case(j))
                r = rows[-1]
                msg = r["refused"] or (f"period {r['period_err_pct']:+.1f} %, duty {_fmt_feet(r['duty_err'])}, "
                                       f"phase {_fmt_feet(r['phase_err'])}")
                print(f"{r['clip']:>12} {r['setting']:>10}: {'PASS' if r['pass'] else 'miss'} {msg}", flush=True)
    seconds = time.perf_counter() - t_start
    defaults = dataclasses.asdict(Damage())
    result = {
        "meta": {
            "date": DATE,
            "machine": args.machine,
            "command": "python experiments/bench_gait_accuracy.py" + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip(),
            "versions": _versions(),
            "seconds": round(seconds, 1),
            "targets": TARGETS,
        },
        "presets": {k: (cam, {f: v for f, v in dataclasses.asdict(d).items()}) for k, (cam, d) in PRESETS.items() if k in settings},
        "damage_defaults": defaults,
        "settings": settings,
        "takes": {"used": used, "rejected": rejected},
        "rows": rows,
    }
    n_pass = sum(r["pass"] for r in rows)
    n_ref = sum(bool(r["refused"]) for r in rows)
    print(f"{len(rows)} clips: {n_pass} meet every target, {n_ref} refused ({seconds:.0f} s)")
    if not args.no_docs:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
        args.md.write_text(markdown(result))
        print(f"wrote {args.json} and {args.md}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
