"""`python -m vian_jax.evaluate RUN_DIR`: a run's policy in its task's evaluation protocol, the run's
eval.num_trials trials (gaits: the paper's 20 randomized trials of "move forward 10 m"; a smoke run records 4).

The protocol and its measures are the task's own (vian_jax.tasks): for gaits success, speed, stamp
and movement consistency (vian_jax.tasks.gait.record), for the backflip its flip measures
(vian_jax.tasks.backflip.record). Results go to RUN_DIR/eval.json and a printed table.

    python -m vian_jax.evaluate RUN_DIR                       # the run's own configuration -> eval.json
    python -m vian_jax.evaluate RUN_DIR env.sim_dt=0.005 eval.seed=99   # overrides -> eval_<overrides>.json
    python -m vian_jax.evaluate RUN_DIR engine=mujoco         # the deployed controller in the C engine (vian_jax.learn.sim2sim)

Overrides (the training CLI's ``key=value``) change how the run is evaluated (``eval.*``, ``env.*``,
``randomize``), for this evaluation only; one that changes what the policy was trained on (clip,
variant, seed, ``ppo.*``, ...) is refused. Their results go to a file of their own (or ``--out``).
A results file already there is never replaced unasked: the new one goes beside it (eval.2.json,
...), or over it with ``--overwrite``. The run folder's files are checked against its manifest
first, and the results record the SHA-256 of the config, reference and policy they used.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vian_jax.config import TrainConfig
from vian_jax.learn import runs

# Importing this module loads neither JAX nor MJX (the task registry is read when a function needs it):
# `main` silences the libraries' start-up lines first, and a worker process of the C-engine evaluation,
# which imports the command's module again, starts quiet.


def evaluate(run_dir: str | Path, *, cfg: TrainConfig | None = None, env=None, reference=None, num_trials: int | None = None,
             out: str | Path | None = None, overrides: list[str] | tuple[str, ...] = (), eval_env=None) -> dict:
    """Evaluates the run in `run_dir` with its task's protocol (`Task.evaluate`, in the evaluation's env
    `runs.eval_env` with the run's policy), writes the results to `out` (default RUN_DIR/eval.json)
    and returns them: task, clip and variant, then the protocol's summary, protocol and trials, and
    the SHA-256 of the run's files it used (`files`: config.yaml, reference.npz, the policy).
    The file is written through a temporary name and a rename (an interrupted write leaves the old one).

    `env` and `reference` are the run's own when the caller has them (training does); `eval_env`
    the evaluation's env when the caller built it (`runs.eval_env`; training's, whose rollout it
    compiled during the epochs: vian_jax.learn.train.LaterEvaluation); `overrides` are only
    recorded (under "overrides"): the caller applies them to `cfg`.
    """
    from vian_jax import tasks

    run_dir = Path(run_dir)
    cfg = cfg or runs.load_config(run_dir)
    task = tasks.get(cfg.task)
    if reference is None:
        reference = runs.load_reference(run_dir)
    eval_env = eval_env if eval_env is not None else runs.eval_env(cfg, reference, env=env)
    policy = runs.load_policy(run_dir, eval_env, cfg)
    results = {"task": cfg.task, "clip": cfg.clip, "variant": cfg.variant,
               **task.evaluate(eval_env, policy, cfg, num_trials)}
    if overrides:
        results["overrides"] = list(overrides)
    results["files"] = runs.file_hashes(run_dir)
    runs.write_results(results, out or runs.results_path(run_dir))
    return results


def format_table(results: dict) -> str:
    """The printed table of an eval.json, its task's (gaits: the paper's four measures)."""
    from vian_jax import tasks

    return tasks.get(results.get("task", "gait")).format_table(results)


def trials_line(run_dir: Path, cfg: TrainConfig, trials: int | None) -> str:
    """How many trials an evaluation runs, and why: `--trials`, or the run's own eval.num_trials
    (with the task's default beside it where the run records another number, as a smoke run does)."""
    if trials is not None:
        return f"{trials} trials (--trials)"
    ev = runs.resolved_eval(cfg)
    default = type(ev)().num_trials
    why = "" if ev.num_trials == default else f"; the task's default is {default}, which --trials {default} runs"
    return f"{ev.num_trials} trials: the run's eval.num_trials in {run_dir / 'config.yaml'}{why}"


def main(argv: list[str] | None = None) -> None:
    from vian_jax import cli
    from vian_jax._compat import ensure_brax_compat

    cli.quiet_third_party()
    ensure_brax_compat()
    parser = argparse.ArgumentParser(prog="python -m vian_jax.evaluate", description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("run_dir", help="a run folder written by python -m vian_jax.train")
    parser.add_argument("overrides", nargs="*", help="key=value changes to how the run is evaluated (eval.*, env.*, randomize),"
                        " e.g. env.sim_dt=0.005 eval.seed=99")
    parser.add_argument("--trials", type=cli.positive_int, default=None, help="number of trials, a positive integer"
                        " (default: the run's eval.num_trials)")
    parser.add_argument("--out", default=None, help="results file (default RUN_DIR/eval.json, or RUN_DIR/eval_<overrides>.json"
                        " with overrides; a file already there is kept and the results go beside it)")
    parser.add_argument("--overwrite", action="store_true", help="replace the results file if it exists")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir)
    if not (run_dir / "config.yaml").exists():
        parser.error(f"{run_dir}: no config.yaml (not a vian_jax run folder)")
    for o in args.overrides:
        if "=" not in o:
            parser.error(f"override {o!r}: expected key=value (e.g. env.sim_dt=0.005)")
    with cli.cli_errors(ValueError, OSError):  # e.g. policy/ deleted or params.msgpack damaged: one line, exit 2
        from vian_jax.learn import sim2sim

        engine, config_overrides = sim2sim.split_engine(args.overrides)  # engine=mujoco: the C engine
        runs.check_eval_overrides(run_dir, config_overrides)
        cfg = runs.load_config(run_dir, config_overrides)
        runs.use_compilation_cache(cfg.compilation_cache)  # a second evaluation loads its compiled rollout
        print(f"[vian_jax] {trials_line(run_dir, cfg, args.trials)}", flush=True)
        wanted = Path(args.out) if args.out else runs.results_path(run_dir, args.overrides)
        out = runs.unused_path(wanted, args.overwrite)
        if out != wanted:
            print(f"[vian_jax] {wanted} is kept (pass --overwrite to replace it): results go to {out}", flush=True)
        run = sim2sim.evaluate if engine == "mujoco" else evaluate
        results = run(run_dir, cfg=cfg, num_trials=args.trials, out=out, overrides=config_overrides)
    print(format_table(results))
    print(f"[vian_jax] results: {out}")


if __name__ == "__main__":
    main()
