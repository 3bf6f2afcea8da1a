"""Why a backflip policy's C-engine success differs from its MJX success: the C-engine protocol with one
difference to MJX's training model taken away at a time.

    python experiments/sim2sim_backflip.py RUN_DIR [--trials 20] [--workers 2] [--set eval.randomize=false ...]

Rows (each the backflip protocol of ``python -m vian_jax.evaluate RUN_DIR engine=mujoco``,
vian_jax/learn/sim2sim.py, with the run's Table I and the same trial seeds):

* ``C engine``: as evaluated (full collisions, 2 ms physics step);
* ``5 ms step``: the MJX env's physics step;
* ``no shin collisions``: the calf capsules do not collide (the MJX model has feet-only contacts);
* ``feet-only collisions``: trunk, hips, thighs and calves do not collide (MJX's contact set);
* ``no latency``: the Table I latency row off (a check on the delay's effect).

and ``MJX`` (the run's own evaluation, ``python -m vian_jax.evaluate RUN_DIR``, when eval.json is
there; its randomized models are drawn apart from the C engine's). Writes
RUN_DIR/sim2sim_backflip.json and .md and prints the table: success, crash, landed, max rotation,
the share of trials whose first non-foot contact with the floor is a shin (calf), and the mean
landing tilt.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path


def _row(label: str, r: dict) -> dict:
    trials = r["trials"]
    first = [t.get("first_body_contact") or "" for t in trials]
    return {"row": label, "success": r["success_rate"], "crash": r["crash_rate"], "landed": r["landed_rate"],
            "max_rotation": r["mean_max_rotation"], "landing_tilt": r["mean_landing_tilt"],
            "shin_first": sum("calf" in f.split(" s ", 1)[-1] and "thigh" not in f and "hip" not in f and "trunk" not in f
                              for f in first) / len(trials) if "engine" in r else None,
            "trials": len(trials)}


def main() -> None:
    """CLI entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("--trials", type=int, default=None, help="trials per row (default: the run's eval.num_trials)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="configuration overrides for every row, e.g. eval.randomize=false (the nominal robot)")
    args = parser.parse_args()

    from vian_jax._compat import ensure_brax_compat
    from vian_jax.learn import runs, sim2sim

    ensure_brax_compat()
    run_dir = Path(args.run_dir)
    cfg = runs.load_config(run_dir, list(args.set))
    if cfg.task != "backflip":
        raise SystemExit(f"{run_dir}: task {cfg.task!r}; expected a task=backflip run")
    base = sim2sim.Perturbation()
    variants = [
        ("C engine", cfg, sim2sim.PHYSICS_DT, base),
        ("5 ms step", cfg, 0.005, base),
        ("no shin collisions", cfg, sim2sim.PHYSICS_DT, dataclasses.replace(base, collision_off=("calf",))),
        ("feet-only collisions", cfg, sim2sim.PHYSICS_DT,
         dataclasses.replace(base, collision_off=("trunk", "hip", "thigh", "calf"))),
        ("no latency", runs.load_config(run_dir, [*args.set, "env.randomization.latency=false"]),
         sim2sim.PHYSICS_DT, base),
    ]
    rows = []
    mjx = run_dir / "eval.json"
    if mjx.exists() and not args.set:
        rows.append(_row("MJX (eval.json)", json.loads(mjx.read_text())))
    for label, c, dt, pert in variants:
        r = sim2sim.evaluate(run_dir, cfg=c, num_trials=args.trials, out=run_dir / "sim2sim_backflip_row.json",
                             physics_dt=dt, pert=pert, workers=args.workers)
        rows.append(_row(label, r))
        print(f"[sim2sim_backflip] {label:<22} success {r['success_rate']:.2f} crash {r['crash_rate']:.2f}", flush=True)
    (run_dir / "sim2sim_backflip_row.json").unlink(missing_ok=True)
    (run_dir / "sim2sim_backflip.json").write_text(json.dumps(rows, indent=2))
    head = "| row | success | crash | landed | max rotation [rad] | landing tilt [rad] | first contact a shin | trials |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        shin = "-" if r["shin_first"] is None else f"{r['shin_first']:.2f}"
        lines.append(f"| {r['row']} | {r['success']:.2f} | {r['crash']:.2f} | {r['landed']:.2f} | {r['max_rotation']:.2f} |"
                     f" {r['landing_tilt']:.2f} | {shin} | {r['trials']} |")
    (run_dir / "sim2sim_backflip.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
