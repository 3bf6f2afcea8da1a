"""Perturbations in the C engine: success against trunk-push size, a slippery patch, a payload.

    python experiments/sim2sim_pushes.py RUN_DIR [--forces 0 50 100 150 200] [--slippery 0.2] [--payload 3] [--trials 20]

Each row is the C-engine 10 m protocol (vian_jax.learn.sim2sim: full-collision model, Table I, the deployed
controller) with one perturbation: a lateral push of F newtons for 0.1 s at t = 3 s (--push-time) (impulse 0.1 F N s),
the feet's friction set to mu on x in [2, 4] m, or a mass on the trunk. Rows go to
RUN_DIR/sim2sim_perturbations.json and .md, success against push size to RUN_DIR/sim2sim_pushes.png.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    """CLI entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("--forces", type=float, nargs="*", default=[0.0, 50.0, 100.0, 150.0, 200.0], help="push sizes [N]")
    parser.add_argument("--slippery", type=float, nargs="*", default=[0.2], help="friction of the slippery patch")
    parser.add_argument("--payload", type=float, nargs="*", default=[3.0], help="trunk payloads [kg]")
    parser.add_argument("--push-time", type=float, default=3.0, help="when the push starts [s]")
    parser.add_argument("--trials", type=int, default=None, help="trials per row (default: the run's eval.num_trials)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    from vian_jax._compat import ensure_brax_compat
    from vian_jax.learn import runs, sim2sim

    ensure_brax_compat()
    run_dir = Path(args.run_dir)
    cfg = runs.load_config(run_dir)
    perts = ([sim2sim.Perturbation(push_force=f, push_time=args.push_time) for f in args.forces]
             + [sim2sim.Perturbation(slippery_friction=mu) for mu in args.slippery]
             + [sim2sim.Perturbation(payload=kg) for kg in args.payload])
    rows = []
    for i, pert in enumerate(perts):
        res = sim2sim.evaluate(run_dir, cfg=cfg, num_trials=args.trials, out=run_dir / f".sim2sim_pert_{i}.json",
                               pert=pert, workers=args.workers)
        (run_dir / f".sim2sim_pert_{i}.json").unlink()
        rows.append({"perturbation": pert.label(), "push_force_n": pert.push_force, "push_impulse_ns": pert.push_force * pert.push_duration,
                     **{k: res[k] for k in ("success_rate", "mean_speed", "mean_stamp_consistency", "mean_movement_consistency",
                                            "num_trials")},
                     "fell": sum(t["fell"] for t in res["trials"]), "left_corridor": sum(t["left_corridor"] for t in res["trials"])})
        print(f"{pert.label():<40} success {res['success_rate']:.2f}  speed {res['mean_speed']:.3f}", flush=True)
    (run_dir / "sim2sim_perturbations.json").write_text(json.dumps({"engine": res["engine"], "rows": rows}, indent=2))
    lines = ["| perturbation | success | speed m/s | stamp | movement | fell | left corridor | trials |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['perturbation']} | {r['success_rate']:.2f} | {r['mean_speed']:.3f} | {r['mean_stamp_consistency']:.3f} |"
              f" {r['mean_movement_consistency']:.3f} | {r['fell']} | {r['left_corridor']} | {r['num_trials']} |" for r in rows]
    (run_dir / "sim2sim_perturbations.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pushes = [r for r in rows if not r["perturbation"].startswith(("slippery", "payload"))]
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.plot([r["push_impulse_ns"] for r in pushes], [r["success_rate"] for r in pushes], "o-")
    ax.set_xlabel("lateral push impulse over 0.1 s [N s]")
    ax.set_ylabel("success (10 m)")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"C engine, {cfg.clip}")
    fig.tight_layout()
    fig.savefig(run_dir / "sim2sim_pushes.png", dpi=120)


if __name__ == "__main__":
    main()
