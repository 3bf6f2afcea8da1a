"""Reproduce the paper's Table II: RL / X11 / VIAN x clips x reference indexing, trained and evaluated here.

    python experiments/paper_table.py --out docs/paper_table.md [--runs runs/paper] [--only ROW...] \\
        [--seeds 0 1 2] [HYDRA_OVERRIDES...]
    python experiments/paper_table.py --out table.md --from-runs RUN_DIR... [--stored] [HYDRA_OVERRIDES...]

A row is VARIANT:CLIP[:INDEX]: a variant (vian, rl, rl_folded, x11), a clip (horse, dog, or a
keypoint file such as real_clips/dog_pace.csv with mapping=vian among the overrides) and the
reference indexing (cycle or time; default: the variant's own, time for rl). Each (row, seed) is one
`python -m vian_jax.train` run (the same code path as the CLI); X11 rows play the X-11 reference
open loop and are run once (no training, so no seed). Extra arguments are Hydra overrides applied to
every run (e.g. `ppo.num_timesteps=30000000`, `preset=smoke` for a CPU check). Writes a markdown
table beside the paper's numbers (docs/paper.md): per row the mean and the standard deviation over
the seeds' runs, and a JSON file with every run's results by row ("vian:horse:time": [run, ...]).

`--from-runs` trains nothing: it evaluates existing run folders again (each folder's config.yaml,
with the overrides applied on top, e.g. `env.steering.gain=0`), so runs trained on a GPU can be
tabulated on any machine; folders of the same variant, clip and indexing (different seeds) make one
row. The wall column is then the evaluation's. With `--stored` it evaluates nothing either and
tabulates each folder's own eval.json (e.g. the GPU's evaluation at the end of training); wall is 0.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

# Rollout videos render headless; MuJoCo picks its OpenGL backend when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

PAPER = {  # (success, speed m/s, stamp, movement) from the paper's Table II
    ("rl", "dog"): (0.55, 0.21, 0.16, 0.37),
    ("x11", "dog"): (0.0, 0.05, 0.2, 0.52),
    ("vian", "dog"): (0.8, 0.32, 0.21, 0.36),
    ("rl", "horse"): (0.55, 0.42, 0.06, 0.41),
    ("x11", "horse"): (0.0, -0.02, 0.12, 0.29),
    ("vian", "horse"): (0.75, 0.48, 0.08, 0.42),
}
#: The default rows: per built-in clip the paper's three types, each with both reference indexings
#: (rl in time is the paper's baseline; rl_folded is the raw reference folded into one cycle).
ORDER = [(v, g, i) for g in ("dog", "horse") for v, i in
         (("rl", "time"), ("rl_folded", "cycle"), ("x11", "cycle"), ("x11", "time"), ("vian", "cycle"), ("vian", "time"))]
#: The four measures of Table II (keys of eval.json) and their column titles.
MEASURES = (("success_rate", "Success rate"), ("mean_speed", "Speed (m/s)"),
            ("mean_stamp_consistency", "Stamp"), ("mean_movement_consistency", "Movement"))
GAITS = {"horse_walk": "horse", "dog_trot": "dog"}


def clip_name(clip: str) -> str:
    """Row name of a clip: horse / dog for the built-in gaits, else the file's stem."""
    return GAITS.get(clip, Path(str(clip)).stem)


def parse_row(text: str) -> tuple[str, str, str | None]:
    """VARIANT:CLIP[:INDEX] -> (variant, clip, index or None: the variant's own)."""
    from vian_jax import config as config_lib

    parts = text.split(":")
    if len(parts) not in (2, 3) or parts[0] not in config_lib.VARIANTS or (len(parts) == 3 and parts[2] not in config_lib.INDEXES):
        raise ValueError(f"paper_table.py --only {text!r}: expected VARIANT:CLIP[:INDEX] with VARIANT one of "
                         f"{config_lib.VARIANTS} and INDEX one of {config_lib.INDEXES}")
    return parts[0], parts[1], parts[2] if len(parts) == 3 else None


def clip_overrides(clip: str) -> list[str]:
    """Hydra overrides that select `clip`: gait=<g> for the built-in gaits, clip=<path> otherwise."""
    return [f"gait={clip}"] if clip in GAITS.values() else [f"clip={clip}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="paper_table.md", help="markdown output")
    parser.add_argument("--runs", default="runs/paper_table", help="folder for the run folders")
    parser.add_argument("--only", nargs="*", default=None, help="rows to run, e.g. vian:horse:time rl:dog x11:dog")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0], help="training seeds of each learned row")
    parser.add_argument("--from-runs", nargs="+", default=None, metavar="RUN_DIR",
                        help="evaluate these run folders again instead of training")
    parser.add_argument("--stored", action="store_true", help="with --from-runs: read each folder's eval.json")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = parser.parse_args()
    if args.stored and (not args.from_runs or args.overrides):
        parser.error("--stored reads the folders' own eval.json: it needs --from-runs and takes no overrides")
    if args.from_runs:
        results = evaluate_runs([Path(d) for d in args.from_runs], args.overrides, stored=args.stored)
        write_table(args.out, results, args.overrides)
        return

    from vian_jax import config as config_lib
    from vian_jax.learn import train

    rows = ORDER if not args.only else [parse_row(r) for r in args.only]
    results: list[dict] = []
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for variant, clip, index in rows:
        for seed in args.seeds[:1] if variant == "x11" else args.seeds:
            over = [*clip_overrides(clip), f"variant={variant}", f"seed={seed}"]
            if index is not None:
                over.append(f"reference.index={index}")
            cfg = config_lib.compose([*over, *args.overrides])
            run_dir = Path(args.runs) / f"{clip_name(cfg.clip)}_{variant}_{config_lib.reference_index(cfg)}_s{seed}_{stamp}"
            cfg = config_lib.replace(cfg, run_dir=str(run_dir))
            t0 = time.perf_counter()
            train.run(cfg)
            res = json.loads((run_dir / "eval.json").read_text())
            results.append(_row_result(cfg, res, time.perf_counter() - t0, run_dir))
    write_table(args.out, results, args.overrides)


def _row_result(cfg, res: dict, wall: float, run_dir: Path) -> dict:
    from vian_jax import config as config_lib

    out = {**res, "wall_s": wall, "run_dir": str(run_dir), "seed": cfg.seed,
           "row": [cfg.variant, clip_name(cfg.clip), config_lib.reference_index(cfg)]}
    print(f"[paper_table] {':'.join(out['row'])} seed {cfg.seed} success {res['success_rate']:.2f} "
          f"speed {res['mean_speed']:.3f} wall {wall:.0f}s", flush=True)
    return out


def evaluate_runs(run_dirs: list[Path], overrides: list[str], stored: bool = False) -> list[dict]:
    """Evaluates each run folder again (its config.yaml plus `overrides`), or with `stored` reads its
    eval.json; one result per folder."""
    from vian_jax.learn import evaluate, runs

    results = []
    for run_dir in run_dirs:
        if not (run_dir / "config.yaml").is_file():
            raise FileNotFoundError(f"paper_table.py --from-runs: {run_dir}/config.yaml not found (not a run folder)")
        cfg = runs.load_config(run_dir, overrides)
        if cfg.task != "gait":
            raise ValueError(f"paper_table.py --from-runs: {run_dir} is task={cfg.task}: Table II has gaits only")
        if stored:
            if not (run_dir / "eval.json").is_file():
                raise FileNotFoundError(f"paper_table.py --stored: {run_dir}/eval.json not found (the run was not evaluated)")
            results.append(_row_result(cfg, json.loads((run_dir / "eval.json").read_text()), 0.0, run_dir))
            continue
        runs.use_compilation_cache(cfg.compilation_cache)  # runs of one clip and network share the compiled rollout
        t0 = time.perf_counter()
        # never over the run's own eval.json: eval_paper_table.json, or eval_<overrides>.json
        out = runs.results_path(run_dir, overrides) if overrides else run_dir / "eval_paper_table.json"
        res = evaluate.evaluate(run_dir, cfg=cfg, out=out, overrides=overrides)
        results.append(_row_result(cfg, res, time.perf_counter() - t0, run_dir))
    return results


def group_rows(results: list[dict]) -> list[tuple[tuple[str, str, str], list[dict]]]:
    """Results grouped by row (variant, clip, index): ORDER's rows first, then the others as they came."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in results:
        groups.setdefault(tuple(r["row"]), []).append(r)
    rank = {row: k for k, row in enumerate(ORDER)}
    return sorted(groups.items(), key=lambda kv: rank.get(kv[0], len(rank)))


def mean_spread(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; 0 for one value) of `values`."""
    v = np.asarray(values, dtype=np.float64)
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def format_cell(values: list[float], paper: float | None, digits: int) -> str:
    """'mean' (one run) or 'mean ± std' over the runs, with the paper's number in brackets when there is one."""
    mean, std = mean_spread(values)
    text = f"{mean:.{digits}f}" + (f" ± {std:.{digits}f}" if len(values) > 1 else "")
    return text + (f" ({paper})" if paper is not None else "")


def row_title(variant: str, clip: str) -> str:
    """Table II's type names: RL(dog), X11(horse), VIAN(...), RL-folded(...)."""
    name = {"vian": "VIAN", "rl": "RL", "rl_folded": "RL-folded", "x11": "X11"}[variant]
    return f"{name}({clip})"


def write_table(out: str, results: list[dict], overrides: list[str]) -> None:
    """Writes the markdown table (ours beside the paper's) to `out` and the results as JSON beside it."""
    import jax

    device = f"{jax.device_count()} x {jax.devices()[0].device_kind}"
    lines = [
        f"Measured {time.strftime('%Y-%m-%d')} on {device}, jax {jax.__version__}; overrides: {' '.join(overrides) or '(defaults)'}.",
        "Ours: 20 randomized trials of the 10 m task per run (docs/training.md), mean ± std over the runs "
        "(training seeds); paper's numbers in brackets.",
        "",
        "| Type | Reference | Runs | " + " | ".join(t for _, t in MEASURES) + " | wall (s) |",
        "|---|---|---|" + "---|" * len(MEASURES) + "---|",
    ]
    for (variant, clip, index), runs in group_rows(results):
        paper = PAPER.get((variant, clip))
        cells = [format_cell([r[k] for r in runs], None if paper is None else paper[j], 2 if j == 0 else 3)
                 for j, (k, _) in enumerate(MEASURES)]
        wall = mean_spread([r["wall_s"] for r in runs])[0]
        lines.append(f"| {row_title(variant, clip)} | {index} | {len(runs)} | " + " | ".join(cells) + f" | {wall:.0f} |")
    text = "\n".join(lines) + "\n"
    Path(out).write_text(text)
    runs_by_row = {":".join(row): runs for row, runs in group_rows(results)}
    Path(out).with_suffix(".json").write_text(json.dumps(runs_by_row, indent=2))
    print(text)


if __name__ == "__main__":
    main()
