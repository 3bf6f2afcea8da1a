"""What the terrain steps cost in MJX, and the contact-slot limit that removes most of it.

    python experiments/steps_contacts.py --batch 128 --steps 50 --out steps_contacts.json

MJX gives every candidate geom pair a contact slot in every physics step, touching or not, and the
constraint solver works on all of them: the flat scene has 4 slots (foot spheres x floor), the
steps scene 44 (4 feet x (floor + 10 boxes)), so the solver's constraint rows go from 40 to 200.
At most 8 of those slots can ever touch at once: a foot sphere (radius 0.02 m) meets the floor and
at most one step (the floor gaps between steps are at least 0.18 m), so 2 per foot. The custom
numeric ``max_contact_points`` = 8 (assets/a1_mjcf/scene_steps.xml) makes MJX keep the 8 slots of
smallest distance after the collision pass, which always include every touching one.

Rows, each the gait env under Brax's DomainRandomizationVmapWrapper with Table I and the terrain
steps (``env.scene=steps env.randomization.terrain_steps=true``, the gaits' default), timed as in bench_env.py:

* ``flat``: the flat scene (``env.scene=flat``: Table I without the steps), for scale;
* ``steps_all_slots``: the steps scene with every slot (the numeric removed);
* ``steps``: the steps scene as the file gives it (8 slots).

It also steps ``steps_all_slots`` and ``steps`` side by side from the same states with the same
random actions, and ``steps_all_slots`` once more from states 1e-6 rad away in one joint, and
prints the largest difference of qpos after 1, 10 and all control steps: the limit changes the
trajectories no more than float round-off does (the solver sums its rows in another order; random
actions make robots fall, and a falling robot amplifies any difference).
The rows are compiled first and then timed in turn, repeat by repeat, so that a load that changes
during the run (a shared machine) weighs on each row alike. Prints the slot and constraint-row
counts of each model and writes everything as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np


def _models():
    from vian_jax.sim.robot import constants as c
    from vian_jax.sim.robot.model import load_model

    spec = mujoco.MjSpec.from_file(str(c.SCENE_STEPS_XML))
    for numeric in list(spec.numerics):
        if numeric.name == "max_contact_points":
            spec.delete(numeric)
    return {"flat": load_model("flat"), "steps_all_slots": spec.compile(), "steps": load_model("steps")}


def _env(name: str, model):
    from vian_jax.sim.envs.base import apply_overrides
    from vian_jax.tasks.gait.env import GaitConfig, GaitEnv

    over = {"scene": "flat"} if name == "flat" else {"scene": "steps", "randomization": {"terrain_steps": True}}
    return GaitEnv(apply_overrides(GaitConfig(), over, "experiments/steps_contacts.py"), mj_model=model)


def _wrapped(env, batch: int):
    from brax.envs.wrappers.training import DomainRandomizationVmapWrapper

    return DomainRandomizationVmapWrapper(env, lambda m: env.randomization_fn(m, jax.random.split(jax.random.PRNGKey(1), batch)))


def _rollout(step, action_size: int, steps: int):
    def run(state, key):
        def body(st, i):
            a = jax.random.uniform(jax.random.fold_in(key, i), (st.reward.shape[0], action_size), minval=-1.0, maxval=1.0)
            st = step(st, a)
            return st, st.pipeline_state.qpos

        return jax.lax.scan(body, state, jnp.arange(steps))

    return jax.jit(run)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--steps", type=int, default=50, help="control steps per timed scan")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)

    from mujoco import mjx

    from vian_jax._compat import ensure_brax_compat

    ensure_brax_compat()
    dev = jax.devices()[0]
    meta = {"device": f"{dev.platform}:{dev.device_kind}", "jax": jax.__version__, "mujoco": mujoco.__version__,
            "batch": args.batch, "steps": args.steps, "repeats": args.repeats}
    print(f"[steps_contacts] {meta}", flush=True)
    rows, qpos, programs = {}, {}, {}
    for name, model in _models().items():
        d = mjx.make_data(model)
        env = _env(name, model)
        venv = _wrapped(env, args.batch)
        state = jax.jit(venv.reset)(jax.random.split(jax.random.PRNGKey(0), args.batch))
        run = _rollout(venv.step, env.action_size, args.steps)
        t0 = time.perf_counter()
        programs[name] = (run.lower(state, jax.random.PRNGKey(2)).compile(), state)
        rows[name] = {"contact_slots": int(d._impl.contact.dist.shape[0]), "constraint_rows": int(d._impl.nefc),
                      "compile_s": time.perf_counter() - t0, "times_s": []}
    for _ in range(args.repeats):  # the rows in turn, so that a load changing during the run weighs on each alike
        for name, (compiled, state) in programs.items():
            t0 = time.perf_counter()
            out = compiled(state, jax.random.PRNGKey(2))
            jax.block_until_ready(out)
            rows[name]["times_s"].append(time.perf_counter() - t0)
            qpos[name] = np.asarray(out[1])
    compiled, state = programs["steps_all_slots"]
    nudged = state.replace(pipeline_state=state.pipeline_state.replace(qpos=state.pipeline_state.qpos.at[:, 8].add(1e-6)))
    qpos["nudged"] = np.asarray(compiled(nudged, jax.random.PRNGKey(2))[1])
    for name, r in rows.items():
        r["env_steps_per_s"] = args.batch * args.steps / statistics.median(r["times_s"])
        print(f"[steps_contacts] {name:>16}: {r['contact_slots']:>3} contact slots, {r['constraint_rows']:>3}"
              f" constraint rows, {r['env_steps_per_s']:>10,.0f} env steps/s (compile {r['compile_s']:.0f} s)", flush=True)
    limit = np.abs(qpos["steps"] - qpos["steps_all_slots"]).max(axis=(1, 2))
    nudge = np.abs(qpos["nudged"] - qpos["steps_all_slots"]).max(axis=(1, 2))
    at = sorted({1, min(10, args.steps), args.steps})
    result = {"meta": meta, "rows": rows, "after_control_steps": at,
              "max_abs_qpos_difference_slot_limit": [float(limit[t - 1]) for t in at],
              "max_abs_qpos_difference_1e-6_nudge": [float(nudge[t - 1]) for t in at]}
    for t in at:
        print(f"[steps_contacts] after {t:>3} control steps x {args.batch} envs, largest qpos difference: 8 slots vs 44"
              f" {limit[t - 1]:.1e}, a 1e-6 rad nudge with 44 slots {nudge[t - 1]:.1e}", flush=True)
    rate = {name: r["env_steps_per_s"] for name, r in rows.items()}
    print(f"[steps_contacts] speed-up of the slot limit: {rate['steps'] / rate['steps_all_slots']:.2f}x;"
          f" steps / flat: {rate['steps'] / rate['flat']:.2f} (all slots: {rate['steps_all_slots'] / rate['flat']:.2f})",
          flush=True)
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
