"""Reproduces the measurements quoted in docs/model.md: ``python -m vian_jax.sim.robot.measure``.

1. Standing 5 s at the ``home`` pose: C engine (1 and 100 solver iterations) and MJX (CPU, one world).
2. A 10 cm drop with 1, 4 and 100 solver iterations (C engine).
3. Reading foot contact in MJX: contact distance vs foot height vs normal force, with the front feet
   on a 5 cm step and the FR foot lifted for 0.3 s.

Takes about a minute on a CPU (two MJX compiles).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from vian_jax.sim.robot import constants as c
from vian_jax.sim.robot.model import feet_terrain_distance, load_mjx, load_model, step_geom_ids, step_geometry

_STAND = int(round(5.0 / c.SIM_DT))


def _ids(m: mujoco.MjModel, obj: mujoco.mjtObj, names: tuple[str, ...]) -> np.ndarray:
    return np.array([mujoco.mj_name2id(m, obj, n) for n in names])


def _roll_pitch(quat: np.ndarray) -> tuple[float, float]:
    w, x, y, z = quat
    return (float(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))),
            float(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))))


def _report_stand(label: str, qpos: np.ndarray, max_xy: np.ndarray, feet_z: np.ndarray) -> None:
    roll, pitch = _roll_pitch(qpos[3:7])
    print(f"{label:28s} z {qpos[2]:.4f} m  x {qpos[0] * 100:+.2f} cm  y {qpos[1] * 100:+.2f} cm  "
          f"max|x| {max_xy[0] * 100:.2f} cm  pitch {pitch:+.4f}  roll {roll:+.4f}  "
          f"penetration {(c.FOOT_RADIUS - feet_z).max() * 1e3:.2f} mm  "
          f"joint sag {np.round(qpos[7:] - c.NOMINAL_JOINTS, 3)}")


def standing() -> None:
    """Standing 5 s in the C engine and in MJX."""
    print("## standing 5 s, ctrl = home pose")
    for iters, ls in ((1, 5), (100, 50)):
        m = load_model("flat")
        m.opt.iterations, m.opt.ls_iterations = iters, ls
        sites = _ids(m, mujoco.mjtObj.mjOBJ_SITE, c.FEET_SITES)
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        max_xy = np.zeros(2)
        for _ in range(_STAND):
            mujoco.mj_step(m, d)
            max_xy = np.maximum(max_xy, np.abs(d.qpos[:2]))
        _report_stand(f"C engine {iters}/{ls}", d.qpos.copy(), max_xy, d.site_xpos[sites, 2])
        print(f"{'':28s} solver iterations used in the last step: {d.solver_niter[0]}")

    m, mx = load_mjx("flat")
    sites = _ids(m, mujoco.mjtObj.mjOBJ_SITE, c.FEET_SITES)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)

    def body(dx, _):
        dx = mjx.step(mx, dx)
        return dx, dx.qpos[:2]

    t0 = time.perf_counter()
    run = jax.jit(lambda dx: jax.lax.scan(body, dx, None, length=_STAND)).lower(mjx.put_data(m, d)).compile()
    t1 = time.perf_counter()
    dx, xy = run(mjx.put_data(m, d))
    jax.block_until_ready(dx)
    t2 = time.perf_counter()
    _report_stand("MJX 1/5 (float32)", np.asarray(dx.qpos), np.abs(np.asarray(xy)).max(0),
                  np.asarray(dx.site_xpos[sites, 2]))
    print(f"{'':28s} compile {t1 - t0:.1f} s, {_STAND} steps {t2 - t1:.2f} s")


def drop() -> None:
    """A 10 cm drop onto the floor with different solver iteration counts (C engine)."""
    print("## 10 cm drop, C engine")
    for iters, ls in ((1, 5), (4, 10), (100, 50)):
        m = load_model("flat")
        m.opt.iterations, m.opt.ls_iterations = iters, ls
        sites = _ids(m, mujoco.mjtObj.mjOBJ_SITE, c.FEET_SITES)
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[2] += 0.10
        min_z, pen = np.inf, 0.0
        for _ in range(750):
            mujoco.mj_step(m, d)
            min_z = min(min_z, d.qpos[2])
            pen = max(pen, (c.FOOT_RADIUS - d.site_xpos[sites, 2]).max())
        print(f"iterations {iters:3d}/{ls:2d}: lowest trunk z {min_z:.4f} m, peak penetration "
              f"{pen * 1e3:.1f} mm, after 3 s z {d.qpos[2]:.4f} m, x {d.qpos[0] * 100:+.2f} cm")


def contact_readout(height: float = 0.05, threshold: float = 0.005) -> None:
    """Contact distance vs foot height vs normal force in MJX, front feet on a step."""
    print(f"## foot contact readouts in MJX (front feet on a {height} m step, FR lifted 1.0-1.3 s, "
          f"threshold {threshold * 1e3:.0f} mm / 1 N)")
    m, mx = load_mjx("steps")
    ids = step_geom_ids(m)
    pos, size = step_geometry(jnp.full(len(ids), height), jnp.full(len(ids), 0.22), 0.08)
    mx = mx.replace(geom_pos=mx.geom_pos.at[ids].set(pos), geom_size=mx.geom_size.at[ids].set(size))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    pitch = -np.arctan2(height, 2 * c.HIP_OFFSETS[0, 0])
    d.qpos[2] += height / 2 + 0.005
    d.qpos[3:7] = [np.cos(pitch / 2), 0, np.sin(pitch / 2), 0]
    feet = jnp.asarray(_ids(m, mujoco.mjtObj.mjOBJ_GEOM, c.FEET_GEOMS))
    sites = jnp.asarray(_ids(m, mujoco.mjtObj.mjOBJ_SITE, c.FEET_SITES))
    n = 750
    ctrl = np.tile(c.NOMINAL_JOINTS, (n, 1))
    ctrl[250:325, 1:3] = (1.2, -2.4)  # FR thigh and knee fold: the foot lifts

    def body(dx, u):
        dx = mjx.step(mx, dx.replace(ctrl=u))
        con = dx._impl.contact
        dist = feet_terrain_distance(con.geom, con.dist, feet)
        normal = dx._impl.efc_force[con.efc_address[:, None] + jnp.arange(4)].sum(-1)  # pyramid rows
        mine = (con.geom[None, :, 0] == feet[:, None]) | (con.geom[None, :, 1] == feet[:, None])
        return dx, (dist, dx.site_xpos[sites, 2] - c.FOOT_RADIUS, jnp.where(mine, normal[None], 0.0).sum(-1))

    _, out = jax.jit(lambda dx, u: jax.lax.scan(body, dx, u))(mjx.put_data(m, d), jnp.asarray(ctrl))
    dist, foot_h, force = (np.asarray(a) for a in out)
    on_d, on_h, on_f = dist < threshold, foot_h < threshold, force > 1.0
    print("front feet at 0.8 s: height above floor", foot_h[200, :2].round(4), "m, contact distance",
          dist[200, :2].round(4), "m")
    print("share of steps where height disagrees with distance, per foot:", (on_h != on_d).mean(0).round(3))
    print("share of steps where force > 1 N disagrees with distance, per foot:", (on_f != on_d).mean(0).round(3),
          "of which distance on, force off:", (on_d & ~on_f).mean(0).round(3))
    print("normal forces at 0.9 s:", force[225].round(1), "N, sum", force[225].sum().round(1),
          f"N, m g = {c.TOTAL_MASS * 9.81:.1f} N")
    print("standing 0.5-1 s: force std", force[125:250].std(0).round(2), "N; distance std",
          (dist[125:250].std(0) * 1e3).round(4), "mm")


if __name__ == "__main__":
    standing()
    drop()
    contact_readout()
