"""Environment throughput: the gait env vs raw MJX physics of the same model (vs Playground's Go1).

    python experiments/bench_env.py --out bench_env.json
    python experiments/bench_env.py --batches 1024 4096 8192 16384 --steps 100 --repeats 3 --out bench_env.json

Rows (each at every batch size B, timed as a jitted ``lax.scan`` of ``--steps`` control steps of a
vmapped step, random actions drawn inside the scan, compile timed separately, the median of
``--repeats`` runs after ``block_until_ready``):

* ``gait``: ``vian_jax.tasks.make("gait", scene="flat")`` without randomization, ``jit(scan(vmap(env.step)))``.
  Every row is on flat ground, as Playground's Go1 row and the figures in docs/PERF.md were measured
  (the gaits train on the terrain steps by default; ``--env scene=steps`` gives the steps scene, its
  steps randomized in the ``gait_dr`` rows; experiments/steps_contacts.py compares the two).
* ``gait_dr``: the same env inside ``vian_jax.sim.envs.wrappers.RandomizedVmap`` with the task's
  randomization_fn (model rows batched per env and carried in the env state, latency and external
  force on): what training runs. (Figures in docs/PERF.md before 2026-12-17 used Brax's
  ``DomainRandomizationVmapWrapper``, which held the models as constants of the program.)
* ``gait_dr_push``: ``gait_dr`` with Table I's rows plus the trunk pushes (``randomization.pushes``,
  off by default): what the push row costs per env step.
* ``raw``: ``mjx.step`` of the env's own model (``env.sys``, same batch, ctrl held at the
  nominal pose), ``--steps * 5`` physics steps; reported as physics steps/s and as the equivalent
  env steps/s (physics / 5).
* ``raw_file``: the same for the model exactly as the MJCF file compiles it (sensors on).
* ``playground``: ``mujoco_playground``'s ``Go1JoystickFlatTerrain`` (``registry.load`` with
  ``impl="jax"``, the MJX-JAX backend; playground 0.2.0 defaults to Warp),
  ``jit(scan(vmap(env.step)))``, when the package is importable (on the device, run
  ``.pgbase/prep_pg.py`` first: it strips the Go1 XML's visual meshes).

Prints a table and writes everything (device, versions, per-run times) as JSON to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np


def _timed(fn: Callable, args: tuple, repeats: int) -> tuple[float, list[float], Any]:
    """Compile ``fn`` for ``args``, then run it ``repeats`` times; returns (compile s, run s list, last output)."""
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = compiled(*args)
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    return compile_s, times, out


def _env_rollout(step: Callable, action_size: int, steps: int) -> Callable:
    """jit(state, key) -> (final state, summed reward): ``steps`` vmapped env steps, random actions."""

    def run(state, key):
        def body(carry, i):
            st, acc = carry
            batch = st.reward.shape[0]
            a = jax.random.uniform(jax.random.fold_in(key, i), (batch, action_size), minval=-1.0, maxval=1.0)
            st = step(st, a)
            return (st, acc + jnp.sum(st.reward)), None

        (state, total), _ = jax.lax.scan(body, (state, jnp.zeros(())), jnp.arange(steps))
        return state, total

    return jax.jit(run)


def parse_env_overrides(items: list[str]) -> dict[str, Any]:
    """``["sim_dt=0.005", "reward.scales.motion=2"]`` -> nested dict for ``vian_jax.tasks.make("gait", **...)``."""
    from omegaconf import OmegaConf

    for item in items:
        key, sep, _ = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"bench_env.py --env {item!r}: expected KEY=VALUE, e.g. sim_dt=0.005")
    return OmegaConf.to_container(OmegaConf.from_dotlist(list(items)))


def _gait_env(randomized: bool, overrides: dict[str, Any]):
    from vian_jax import tasks

    over = {"scene": "flat", **overrides}  # flat ground unless --env scene=... (module docstring)
    over["randomization"] = {**over.get("randomization", {}), "enabled": randomized}
    return tasks.make("gait", **over)


def bench_gait(batch: int, steps: int, repeats: int, randomized: bool, overrides: dict[str, Any],
               pushes: bool = False) -> dict[str, Any]:
    if pushes:
        overrides = {**overrides, "randomization": {**overrides.get("randomization", {}), "pushes": True}}
    env = _gait_env(randomized, overrides)
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    if randomized:
        from vian_jax.sim.envs.wrappers import RandomizedVmap, reset_keys

        wrapped = RandomizedVmap(env, env.randomization_fn)
        keys = reset_keys(keys, jax.random.split(jax.random.PRNGKey(1), batch))
        reset, step = jax.jit(wrapped.reset), wrapped.step
    else:
        reset, step = jax.jit(jax.vmap(env.reset)), jax.vmap(env.step)
    state = reset(keys)
    jax.block_until_ready(state.obs)
    compile_s, times, _ = _timed(_env_rollout(step, env.action_size, steps), (state, jax.random.PRNGKey(2)), repeats)
    med = statistics.median(times)
    return {"compile_s": compile_s, "times_s": times, "median_s": med, "env_steps_per_s": batch * steps / med}


def bench_raw(batch: int, steps: int, repeats: int, from_file: bool, overrides: dict[str, Any]) -> dict[str, Any]:
    from mujoco import mjx

    from vian_jax.sim.robot import constants as c, scenes

    env = _gait_env(False, overrides)
    n_sub = env.n_substeps
    if from_file:
        mj = scenes.get(env.config.scene).training_model()
        mj.opt.timestep = env.config.sim_dt  # the file's solver settings, the env's physics step
        model = mjx.put_model(mj)
    else:
        model = env.sys
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), batch))
    data = state.pipeline_state
    ctrl = jnp.broadcast_to(jnp.asarray(c.NOMINAL_JOINTS, jnp.float32), data.ctrl.shape)
    data = data.replace(ctrl=ctrl)
    if from_file:  # the env's data were made for env.sys; rebuild for the file's model
        data = jax.jit(jax.vmap(lambda q, u: mjx.make_data(model).replace(qpos=q, ctrl=u)))(data.qpos, ctrl)

    def run(d):
        def body(dd, _):
            return jax.vmap(lambda x: mjx.step(model, x))(dd), None

        return jax.lax.scan(body, d, None, length=steps * n_sub)[0]

    compile_s, times, _ = _timed(jax.jit(run), (data,), repeats)
    med = statistics.median(times)
    physics = batch * steps * n_sub / med
    return {"compile_s": compile_s, "times_s": times, "median_s": med, "physics_steps_per_s": physics,
            "env_steps_per_s": physics / n_sub, "substeps": n_sub, "sim_dt": float(model.opt.timestep)}


def bench_playground(batch: int, steps: int, repeats: int, impl: str = "jax") -> dict[str, Any]:
    """Playground's Go1 joystick env on MJX backend `impl` (playground 0.2.0 defaults to Warp, not installed here)."""
    from mujoco_playground import registry

    env_cfg = registry.get_default_config("Go1JoystickFlatTerrain")
    env_cfg.impl = impl
    env = registry.load("Go1JoystickFlatTerrain", config=env_cfg)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), batch))
    jax.block_until_ready(state.obs)
    compile_s, times, _ = _timed(_env_rollout(jax.vmap(env.step), env.action_size, steps), (state, jax.random.PRNGKey(2)), repeats)
    med = statistics.median(times)
    return {"compile_s": compile_s, "times_s": times, "median_s": med, "env_steps_per_s": batch * steps / med}


def _playground_available() -> bool:
    try:
        import mujoco_playground  # noqa: F401
    except Exception:  # noqa: BLE001 - any import failure means "not available"
        return False
    return True


ROWS = ("gait", "gait_dr", "gait_dr_push", "raw", "raw_file", "playground")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1024, 4096, 8192, 16384], help="parallel envs")
    parser.add_argument("--steps", type=int, default=100, help="control steps per timed scan")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per row (median reported)")
    parser.add_argument("--rows", nargs="+", default=list(ROWS), choices=ROWS, help="which rows to run")
    parser.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE",
                        help="GaitConfig overrides for our rows, e.g. --env sim_dt=0.005 (4 physics steps per control step)")
    parser.add_argument("--out", type=Path, default=None, help="JSON output path (rewritten after every row)")
    args = parser.parse_args(argv)
    overrides = parse_env_overrides(args.env)

    import mujoco

    from vian_jax._compat import ensure_brax_compat

    ensure_brax_compat()
    rows = list(args.rows)
    if "playground" in rows and not _playground_available():
        print("[bench_env] mujoco_playground is not importable: skipping the playground row", flush=True)
        rows.remove("playground")
    dev = jax.devices()[0]
    meta = {"device": f"{dev.platform}:{dev.device_kind}", "jax": jax.__version__, "mujoco": mujoco.__version__,
            "steps": args.steps, "repeats": args.repeats, "batches": args.batches, "env_overrides": args.env}
    print(f"[bench_env] {meta}", flush=True)
    results: list[dict[str, Any]] = []
    for batch in args.batches:
        for row in rows:
            t0 = time.perf_counter()
            if row == "gait":
                r = bench_gait(batch, args.steps, args.repeats, randomized=False, overrides=overrides)
            elif row == "gait_dr":
                r = bench_gait(batch, args.steps, args.repeats, randomized=True, overrides=overrides)
            elif row == "gait_dr_push":
                r = bench_gait(batch, args.steps, args.repeats, randomized=True, overrides=overrides, pushes=True)
            elif row == "raw":
                r = bench_raw(batch, args.steps, args.repeats, from_file=False, overrides=overrides)
            elif row == "raw_file":
                r = bench_raw(batch, args.steps, args.repeats, from_file=True, overrides=overrides)
            else:
                r = bench_playground(batch, args.steps, args.repeats)
            r.update(row=row, batch=batch, wall_s=time.perf_counter() - t0)
            results.append(r)
            print(f"[bench_env] {row:>10} B={batch:>6}: {r['env_steps_per_s']:>12,.0f} env steps/s "
                  f"(compile {r['compile_s']:.1f} s, median {r['median_s']:.3f} s)", flush=True)
            _write(args.out, meta, results)  # a run cut by a time limit keeps its finished rows

    by = {(r["row"], r["batch"]): r for r in results}
    head = f"{'batch':>7} " + " ".join(f"{row:>12}" for row in rows)
    extra = "  gait/raw  gait_dr/raw" + ("  gait/playground  gait_dr/playground" if "playground" in rows else "")
    print("\nenv steps/s (raw rows: physics steps/s / substeps)")
    print(head + extra)
    for batch in args.batches:
        line = f"{batch:>7} " + " ".join(f"{by[(row, batch)]['env_steps_per_s']:>12,.0f}" for row in rows)
        if "raw" in rows:
            raw = by[("raw", batch)]["env_steps_per_s"]
            for row in ("gait", "gait_dr"):
                line += f"  {by[(row, batch)]['env_steps_per_s'] / raw:>8.2f}" if row in rows else "       -"
        if "playground" in rows:
            pg = by[("playground", batch)]["env_steps_per_s"]
            for row, width in (("gait", 15), ("gait_dr", 18)):
                line += f"  {by[(row, batch)]['env_steps_per_s'] / pg:>{width}.2f}" if row in rows else "  " + "-".rjust(width)
        print(line)
    if args.out is not None:
        print(f"[bench_env] wrote {args.out}", flush=True)
    return 0


def _write(out: Path | None, meta: dict[str, Any], results: list[dict[str, Any]]) -> None:
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({"meta": meta, "results": results}, indent=2))


if __name__ == "__main__":
    sys.exit(main())
