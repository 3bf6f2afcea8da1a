"""`python -m vian_jax.evaluate RUN_DIR`: the paper's task, 20 randomized trials of "move forward 10 m".

Per trial (definitions in docs/method.md):
* success: the trunk reaches x >= `distance` from its start within the time limit, without a fall
  (termination) and never more than `corridor` metres from the start line;
* speed: forward distance / elapsed time, where elapsed time ends at success, at termination, or at
  the time limit;
* stamp consistency: over the trial's steps (until it ends) and the four feet, the fraction where
  the robot's foot contact equals the animal's reference contact d_i;
* movement consistency: over steps and feet where the reference foot speed is at least delta, the
  mean cosine between the reference's and the robot's body-frame foot velocity.
Results go to RUN_DIR/eval.json and a printed table. For gait tasks; the backflip task reports its
own measures (see vian_jax.envs.backflip).

    python -m vian_jax.evaluate RUN_DIR                       # the run's own configuration -> eval.json
    python -m vian_jax.evaluate RUN_DIR env.sim_dt=0.005 eval.seed=99   # overrides -> eval_<overrides>.json
    python -m vian_jax.evaluate RUN_DIR engine=mujoco         # the deployed controller in the C engine (vian_jax.sim2sim)

Overrides (the training CLI's ``key=value``) change the run's stored configuration for this
evaluation only; their results go to a file of their own (or ``--out``), so eval.json, the run's
own evaluation, is never overwritten by a changed one.
"""

from __future__ import annotations

import argparse
import functools
import json
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vian_jax import config as config_lib
from vian_jax import rundir
from vian_jax.config import TrainConfig


def zero_policy(action_size: int):
    """The open-loop X11 variant: zero actions play the reference exactly."""

    def policy(obs, key):
        del key
        batch = jax.tree.leaves(obs)[0].shape[:-1]
        return jnp.zeros(batch + (action_size,)), {}

    return policy


def load_policy(run_dir: Path, env, cfg: TrainConfig):
    """The trained policy of `run_dir` (deterministic per cfg.eval), or the zero policy for variant x11."""
    if cfg.variant == "x11":
        return zero_policy(env.action_size)
    from vian_jax import export

    params = export.load_params(run_dir / "policy", env, cfg)
    return export.make_jax_policy(params, env, cfg, deterministic=cfg.eval.deterministic)


def gait_trace(first, nxt) -> dict:
    """What a gait trial records per step: trunk xy from the start, and the consistency metrics."""
    n = nxt.done.shape[0]
    m = nxt.metrics
    return {
        "xy": nxt.pipeline_state.qpos[:, :2] - first.pipeline_state.qpos[:, :2],
        "stamp": m.get("stamp_consistency", jnp.full((n,), jnp.nan)),
        "motion": m.get("movement_consistency", jnp.full((n,), jnp.nan)),
        "motion_weight": m.get("movement_active", jnp.ones((n,))),
        "out_of_corridor": m.get("out_of_corridor", jnp.zeros((n,))),
    }


def rollout(env, policy, rng, num_trials: int, num_steps: int, randomization_fn=None, trace=gait_trace) -> dict:
    """Runs `num_trials` trials for `num_steps` control steps; returns per-step arrays (steps, trials, ...).

    `trace(first_state, state) -> dict` picks what is recorded after every step (default: `gait_trace`);
    `alive` (1 while the trial had not ended before the step) and `done` are always recorded.
    `randomization_fn` is Brax's `(model, rng) -> (model, in_axes)`, one model per trial.
    """
    from brax.envs.wrappers.training import DomainRandomizationVmapWrapper, VmapWrapper

    k_rand, k_reset, k_act = jax.random.split(rng, 3)
    if randomization_fn is not None:
        venv = DomainRandomizationVmapWrapper(env, functools.partial(randomization_fn, rng=jax.random.split(k_rand, num_trials)))
    else:
        venv = VmapWrapper(env)

    @jax.jit
    def run(k_reset, k_act):
        first = venv.reset(jax.random.split(k_reset, num_trials))

        def step(carry, k):
            state, alive = carry
            action, _ = policy(state.obs, k)
            nxt = venv.step(state, action)
            out = {**trace(first, nxt), "alive": alive, "done": nxt.done}
            return (nxt, alive * (1.0 - nxt.done)), out

        _, traj = jax.lax.scan(step, (first, jnp.ones((num_trials,))), jax.random.split(k_act, num_steps))
        return traj

    return {k: np.asarray(v) for k, v in jax.device_get(run(k_reset, k_act)).items()}


def trial_metrics(traj: dict, dt: float, distance: float, corridor: float) -> dict:
    """Per-trial success, speed and consistencies from `rollout`'s arrays (see module docstring)."""
    x, y = traj["xy"][..., 0], traj["xy"][..., 1]
    alive = traj["alive"] > 0  # alive when the step was taken
    steps, trials = x.shape
    reached = (x >= distance) & alive
    strayed = (np.abs(y) > corridor) & alive
    ended = traj["done"].astype(bool) & alive
    out = []
    for j in range(trials):
        first = lambda m: int(np.argmax(m[:, j])) if m[:, j].any() else None  # noqa: E731
        t_reach, t_stray, t_end = first(reached), first(strayed), first(ended)
        stop = min(t for t in (t_reach, t_stray, t_end, steps - 1) if t is not None)
        success = t_reach is not None and t_reach == stop and (t_stray is None or t_stray > t_reach)
        elapsed = (stop + 1) * dt
        terminated = t_end is not None and t_end == stop and not success
        left = (t_stray is not None and t_stray <= stop) or (terminated and traj["out_of_corridor"][stop, j] > 0)
        live = alive[: stop + 1, j]
        w = traj["motion_weight"][: stop + 1, j] * live
        motion = traj["motion"][: stop + 1, j]
        out.append(
            {
                "success": bool(success),
                "distance": float(x[stop, j]),
                "time": float(elapsed),
                "speed": float(x[stop, j] / elapsed),
                "fell": bool(terminated and not left),
                "left_corridor": bool(left),
                "stamp_consistency": float(np.nanmean(traj["stamp"][: stop + 1, j][live])),
                "movement_consistency": float(np.nansum(motion * w) / max(np.sum(w), 1e-9)),
            }
        )
    return out


def summarize(trials: list[dict]) -> dict:
    keys = ("success", "speed", "stamp_consistency", "movement_consistency", "distance")
    return {
        "success_rate": float(np.mean([t["success"] for t in trials])),
        **{f"mean_{k}": float(np.mean([t[k] for t in trials])) for k in keys if k != "success"},
        "num_trials": len(trials),
    }


def results_path(run_dir: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Path:
    """Where an evaluation of `run_dir` goes: eval.json, or eval_<overrides>.json when it has overrides."""
    if not overrides:
        return Path(run_dir) / "eval.json"
    slug = "_".join(re.sub(r"[^A-Za-z0-9.=-]+", "-", o).replace("=", "-") for o in overrides)
    return Path(run_dir) / f"eval_{slug}.json"


def evaluate(run_dir: str | Path, *, cfg: TrainConfig | None = None, env=None, reference=None, num_trials: int | None = None,
             out: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> dict:
    """Evaluates the run in `run_dir`, writes the results to `out` (default RUN_DIR/eval.json) and returns them.

    `overrides` are only recorded (under "overrides"): the caller applies them to `cfg`.
    """
    from vian_jax import train as train_lib
    from vian_jax.reference import load_reference

    run_dir = Path(run_dir)
    cfg = cfg or config_lib.from_yaml(run_dir / "config.yaml")
    if cfg.task == "backflip":
        from vian_jax import backflip_eval

        return backflip_eval.evaluate_run(run_dir, cfg=cfg, env=env, reference=reference, num_trials=num_trials, out=out,
                                          overrides=overrides)
    ev = cfg.eval
    if reference is None:
        reference = load_reference(run_dir / "reference.npz")
    if env is None:
        env = train_lib.make_env(cfg, reference)
    eval_env = train_lib.make_env(cfg, reference, randomize=ev.randomize, **env_eval_overrides(env, ev))
    n = num_trials or ev.num_trials
    steps = int(round(ev.time_limit / eval_env.dt))
    rfn = train_lib.make_randomization_fn(eval_env)
    policy = load_policy(run_dir, eval_env, cfg)
    traj = rollout(eval_env, policy, jax.random.PRNGKey(ev.seed), n, steps, rfn)
    trials = trial_metrics(traj, float(eval_env.dt), ev.distance, ev.corridor)
    results = {
        "task": cfg.task, "clip": cfg.clip, "variant": cfg.variant,
        "protocol": {"distance_m": ev.distance, "time_limit_s": ev.time_limit, "corridor_m": ev.corridor,
                     "randomize": ev.randomize, "deterministic": ev.deterministic, "seed": ev.seed},
        **summarize(trials),
        "trials": trials,
    }
    if overrides:
        results["overrides"] = list(overrides)
    Path(out or results_path(run_dir)).write_text(json.dumps(results, indent=2))
    return results


def env_eval_overrides(env, ev) -> dict:
    """Environment settings for evaluation: the evaluation's corridor, where the env has one."""
    cfg = getattr(env, "config", None)
    over = {}
    if cfg is not None and hasattr(cfg, "corridor_half_width"):
        over["corridor_half_width"] = ev.corridor
    return over


def format_table(results: dict) -> str:
    """The printed table of an eval.json (gait: the paper's four measures; backflip: its own)."""
    if results.get("task") == "backflip":
        from vian_jax import backflip_eval

        return backflip_eval.format_backflip_table(results)
    head = f"{'variant':<8} {'clip':<12} {'success':>8} {'speed m/s':>10} {'stamp':>7} {'movement':>9} {'trials':>7}"
    row = (
        f"{results['variant']:<8} {Path(str(results['clip'])).stem:<12} {results['success_rate']:>8.2f}"
        f" {results['mean_speed']:>10.3f} {results['mean_stamp_consistency']:>7.3f}"
        f" {results['mean_movement_consistency']:>9.3f} {results['num_trials']:>7d}"
    )
    return head + "\n" + row


def main(argv: list[str] | None = None) -> None:
    from vian_jax import cli
    from vian_jax._compat import ensure_brax_compat

    cli.quiet_third_party()
    ensure_brax_compat()
    parser = argparse.ArgumentParser(prog="python -m vian_jax.evaluate", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", help="a run folder written by python -m vian_jax.train")
    parser.add_argument("overrides", nargs="*", help="key=value changes to the run's configuration, e.g. env.sim_dt=0.005 eval.seed=99")
    parser.add_argument("--trials", type=int, default=None, help="number of trials (default: the run's eval.num_trials)")
    parser.add_argument("--out", default=None, help="results file (default RUN_DIR/eval.json, or RUN_DIR/eval_<overrides>.json with overrides)")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir)
    if not (run_dir / "config.yaml").exists():
        parser.error(f"{run_dir}: no config.yaml (not a vian_jax run folder)")
    for o in args.overrides:
        if "=" not in o:
            parser.error(f"override {o!r}: expected key=value (e.g. env.sim_dt=0.005)")
    with rundir.cli_errors(ValueError, OSError):  # e.g. policy/ deleted or params.msgpack damaged: one line, exit 1
        from vian_jax import sim2sim

        engine, config_overrides = sim2sim.split_engine(args.overrides)  # engine=mujoco: the C engine
        cfg = config_lib.from_yaml(run_dir / "config.yaml", config_overrides)
        out = Path(args.out) if args.out else results_path(run_dir, args.overrides)
        run = sim2sim.evaluate if engine == "mujoco" else evaluate
        results = run(run_dir, cfg=cfg, num_trials=args.trials, out=out, overrides=config_overrides)
    print(format_table(results))
    print(f"[vian_jax] results: {out}")


if __name__ == "__main__":
    main()
