"""`python -m vian_jax.backflip_eval RUN_DIR | --open-loop`: a backflip run's evaluation and the open-loop check.

The protocol, its measures and the open-loop check are the backflip task's (vian_jax.tasks.backflip.record);
this module is :func:`evaluate_run` for a run folder and the command line:

``python -m vian_jax.backflip_eval RUN_DIR`` evaluates a trained run (writes RUN_DIR/eval.json, as
``python -m vian_jax.evaluate RUN_DIR`` does); ``python -m vian_jax.backflip_eval --open-loop``
plays the zero-action plan on the full-collision model in the MuJoCo C engine and prints the
rotation it achieves.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from vian_jax.tasks.backflip.record import format_backflip_table, open_loop_check

_FILE = "vian_jax/tasks/backflip/command.py"


def evaluate_run(run_dir: str | Path, *, cfg=None, env=None, reference=None, num_trials: int | None = None,
                 out: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """Evaluates the backflip run in ``run_dir`` (vian_jax.learn.evaluate.evaluate, refusing a run of another task).

    Uses cfg.eval.num_trials (or ``num_trials``), cfg.eval.seed, cfg.eval.randomize and the run's
    trained policy (zero policy for variant x11); writes ``out`` (default run_dir/eval.json) and returns its content.
    """
    from vian_jax.learn import evaluate as eval_lib, runs

    run_dir = Path(run_dir)
    cfg = cfg or runs.load_config(run_dir)
    if cfg.task != "backflip":
        raise ValueError(f"{_FILE} evaluate_run: {run_dir} is a task={cfg.task!r} run; expected task='backflip'")
    return eval_lib.evaluate(run_dir, cfg=cfg, env=env, reference=reference, num_trials=num_trials, out=out,
                             overrides=overrides)


def main(argv: list[str] | None = None) -> None:
    """``python -m vian_jax.backflip_eval RUN_DIR | --open-loop``."""
    from vian_jax._compat import ensure_brax_compat

    ensure_brax_compat()
    p = argparse.ArgumentParser(prog="python -m vian_jax.backflip_eval", description=__doc__.split("\n")[0])
    p.add_argument("run_dir", nargs="?", help="a backflip run folder written by python -m vian_jax.train task=backflip")
    p.add_argument("--trials", type=int, default=None, help="number of trials (default: the run's eval.num_trials)")
    p.add_argument("--open-loop", action="store_true", help="play the zero-action plan in the C engine (full collision)")
    args = p.parse_args(argv)
    if args.open_loop:
        for label, kw in (("nominal", {}), ("mass x1.1", {"mass_scale": 1.1}), ("latency 20 ms", {"latency_s": 0.02}),
                          ("floor friction 0.5", {"friction": 0.5})):
            r = open_loop_check(**kw)
            print(f"{label:<20} rotation {r['final_rotation']:6.2f} rad (max {r['max_rotation']:5.2f}), peak height "
                  f"{r['peak_height']:.2f} m, landed at {r['landing_time']}, landing tilt {r['landing_tilt']:.2f} rad, "
                  f"crash at {r['crash_time']}, success {r['success']}")
        return
    if not args.run_dir:
        p.error("give RUN_DIR or --open-loop")
    print(format_backflip_table(evaluate_run(args.run_dir, num_trials=args.trials)))


if __name__ == "__main__":
    main()
