"""Reproduce the paper's Table II: RL / X11 / VIAN x dog / horse, trained and evaluated here.

    python experiments/paper_table.py --out docs/paper_table.md [--runs runs/paper] [HYDRA_OVERRIDES...]
    python experiments/paper_table.py --out table.md --from-runs RUN_DIR... [HYDRA_OVERRIDES...]

Each row is one `python -m vian_jax.train gait=<g> variant=<v>` run (the same code path as the CLI);
X11 rows play the X-11 reference open loop (no training). Extra arguments are Hydra overrides applied
to every run (e.g. `ppo.num_timesteps=30000000`, `preset=smoke` for a CPU check). Writes a markdown
table beside the paper's numbers (paper_notes.md) and a JSON file with every run's results.

`--from-runs` trains nothing: it evaluates existing run folders again (each folder's config.yaml,
with the overrides applied on top, e.g. `env.steering.gain=0`), so runs trained on a GPU can be
tabulated on any machine; the wall column is then the evaluation's.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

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
ORDER = [("rl", "dog"), ("x11", "dog"), ("vian", "dog"), ("rl", "horse"), ("x11", "horse"), ("vian", "horse")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="paper_table.md", help="markdown output")
    parser.add_argument("--runs", default="runs/paper_table", help="folder for the run folders")
    parser.add_argument("--only", nargs="*", default=None, help="rows to run, e.g. vian:horse x11:dog")
    parser.add_argument("--from-runs", nargs="+", default=None, metavar="RUN_DIR",
                        help="evaluate these run folders again instead of training")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = parser.parse_args()
    if args.from_runs:
        results, rows = evaluate_runs([Path(d) for d in args.from_runs], args.overrides)
        write_table(args.out, rows, results, args.overrides)
        return

    import jax

    from vian_jax import config as config_lib
    from vian_jax import train

    rows = ORDER if not args.only else [tuple(r.split(":")) for r in args.only]
    results = {}
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for variant, gait in rows:
        run_dir = Path(args.runs) / f"{gait}_{variant}_{stamp}"
        cfg = config_lib.compose([f"gait={gait}", f"variant={variant}", f"run_dir={run_dir}", *args.overrides])
        t0 = time.perf_counter()
        train.run(cfg)
        wall = time.perf_counter() - t0
        res = json.loads((run_dir / "eval.json").read_text())
        res["wall_s"] = wall
        res["run_dir"] = str(run_dir)
        results[f"{variant}:{gait}"] = res
        print(f"[paper_table] {variant}:{gait} success {res['success_rate']:.2f} speed {res['mean_speed']:.3f} wall {wall:.0f}s", flush=True)

    write_table(args.out, rows, results, args.overrides)


def evaluate_runs(run_dirs: list[Path], overrides: list[str]) -> tuple[dict, list[tuple[str, str]]]:
    """Evaluates each run folder again (its config.yaml plus `overrides`); one table row per folder."""
    from vian_jax import config as config_lib
    from vian_jax import evaluate

    results, rows = {}, []
    for run_dir in run_dirs:
        if not (run_dir / "config.yaml").is_file():
            raise FileNotFoundError(f"paper_table.py --from-runs: {run_dir}/config.yaml not found (not a run folder)")
        cfg = config_lib.from_yaml(run_dir / "config.yaml", overrides)
        gait = {"horse_walk": "horse", "dog_trot": "dog"}.get(cfg.clip, cfg.clip)
        key = (cfg.variant, gait)
        if key not in PAPER:
            raise ValueError(f"paper_table.py --from-runs: {run_dir} is variant={cfg.variant} clip={cfg.clip}: no paper row")
        t0 = time.perf_counter()
        # never over the run's own eval.json: eval_paper_table.json, or eval_<overrides>.json
        out = evaluate.results_path(run_dir, overrides) if overrides else run_dir / "eval_paper_table.json"
        res = evaluate.evaluate(run_dir, cfg=cfg, out=out, overrides=overrides)
        res["wall_s"] = time.perf_counter() - t0
        res["run_dir"] = str(run_dir)
        results[f"{cfg.variant}:{gait}"] = res
        rows.append(key)
        print(f"[paper_table] {cfg.variant}:{gait} success {res['success_rate']:.2f} speed {res['mean_speed']:.3f}", flush=True)
    return results, [r for r in ORDER if r in rows]


def write_table(out: str, rows: list[tuple[str, str]], results: dict, overrides: list[str]) -> None:
    """Writes the markdown table (ours beside the paper's) to `out` and the results as JSON beside it."""
    import jax

    device = f"{jax.device_count()} x {jax.devices()[0].device_kind}"
    lines = [
        f"Measured {time.strftime('%Y-%m-%d')} on {device}, jax {jax.__version__}; overrides: {' '.join(overrides) or '(defaults)'}.",
        "Ours: 20 randomized trials of the 10 m task (docs/training.md); paper's numbers in brackets.",
        "",
        "| Type | Success rate | Speed (m/s) | Stamp | Movement | wall (s) |",
        "|---|---|---|---|---|---|",
    ]
    for variant, gait in rows:
        r = results[f"{variant}:{gait}"]
        p = PAPER[(variant, gait)]
        lines.append(
            f"| {variant.upper() if variant != 'vian' else 'VIAN'}({gait}) | {r['success_rate']:.2f} ({p[0]}) |"
            f" {r['mean_speed']:.3f} ({p[1]}) | {r['mean_stamp_consistency']:.3f} ({p[2]}) |"
            f" {r['mean_movement_consistency']:.3f} ({p[3]}) | {r['wall_s']:.0f} |"
        )
    text = "\n".join(lines) + "\n"
    Path(out).write_text(text)
    Path(out).with_suffix(".json").write_text(json.dumps(results, indent=2))
    print(text)


if __name__ == "__main__":
    main()
