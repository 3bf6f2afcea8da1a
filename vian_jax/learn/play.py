"""`python -m vian_jax.play RUN_DIR`: the deployed policy walking in the MuJoCo C engine, the animal's
reference feet beside it.

The walk is :class:`vian_jax.learn.sim2sim.Walk` (full-collision model, the deployed controller, MuJoCo
sensors; unrandomized). Beside the robot (0.6 m to its left, following its trunk) four spheres
play the reference foot trajectory at the controller's phase (nominal stance + f_i(phase), the
zero action's foot targets); small spheres on the robot mark the feet it is commanded to.

Where a display exists, ``mujoco.viewer`` shows it live (``--video`` forces a file instead).
Headless, it renders RUN_DIR/play.mp4 with MuJoCo's offscreen renderer (set MUJOCO_GL=egl or
osmesa); where no OpenGL context can be made it says so in one line and exits 0.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

SIDE_OFFSET = np.array([0.0, 0.6, 0.0])  #: where the reference feet are drawn, from the trunk [m]
_COLORS = np.array([[0.9, 0.2, 0.2, 1], [0.2, 0.4, 0.9, 1], [0.1, 0.7, 0.2, 1], [0.9, 0.7, 0.1, 1]], np.float32)


def marker_positions(walk, cmd) -> tuple[np.ndarray, np.ndarray]:
    """World positions (4, 3) of the reference feet beside the robot and (4, 3) of the commanded feet."""
    from vian_jax.sim.deploy import sample_foot

    ctrl, d = walk.ctrl, walk.data
    ref = sample_foot(ctrl.foot_ref, cmd.phase)
    ref_feet = ctrl.nominal_feet + np.stack([ref[:, 0], np.zeros(4), ref[:, 1]], axis=-1)
    trunk = d.qpos[:3].copy()
    ground = np.array([trunk[0], trunk[1], walk.start[2]])
    rot = d.xmat[walk.trunk_id].reshape(3, 3)
    return ground + SIDE_OFFSET + ref_feet, trunk + cmd.feet @ rot.T


def add_markers(scene, ref_world: np.ndarray, cmd_world: np.ndarray) -> None:
    """Appends the reference feet (r 2 cm) and the commanded feet (r 1 cm) to an ``MjvScene``."""
    import mujoco

    for points, radius, alpha in ((ref_world, 0.02, 1.0), (cmd_world, 0.01, 0.6)):
        for i, p in enumerate(points):
            if scene.ngeom >= scene.maxgeom:
                return
            rgba = _COLORS[i].copy()
            rgba[3] = alpha
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]),
                                np.asarray(p, np.float64), np.eye(3).reshape(-1), rgba)
            scene.ngeom += 1


def scene_option():
    """Shows geom group 3: the full-collision model's body shapes and feet live there (a1_full.xml)."""
    import mujoco

    opt = mujoco.MjvOption()
    opt.geomgroup[3] = 1
    return opt


def _walk(run_dir: Path):
    from vian_jax.learn import export, runs, sim2sim

    cfg = runs.load_config(run_dir)
    if not (run_dir / export.DEPLOY_FILE).exists() or not (run_dir / export.ONNX_FILE).exists():
        print(f"[vian_jax] {run_dir}: writing the controller's file set (policy.onnx, {export.DEPLOY_FILE})", flush=True)
        export.export_run(run_dir)
    setup = sim2sim.TrialSetup(fields={}, latency_substeps=0, force=np.zeros(3))
    return sim2sim.Walk(run_dir, sim2sim.env_config(cfg).scene, setup)


def play_video(run_dir: str | Path, seconds: float, out: str | Path | None = None, size: tuple[int, int] = (640, 480)) -> Path | None:
    """Renders the walk to an mp4 (default RUN_DIR/play.mp4); None (and one line) where no OpenGL context exists."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2
    import mujoco

    run_dir = Path(run_dir)
    walk = _walk(run_dir)
    try:
        renderer = mujoco.Renderer(walk.model, size[1], size[0])
    except Exception as err:  # noqa: BLE001 - no GL here: say so, do not fail
        print(f"[vian_jax] play: no video, no OpenGL context ({type(err).__name__}: {err}); set MUJOCO_GL=egl or osmesa")
        return None
    cam = mujoco.MjvCamera()
    cam.type, cam.trackbodyid = mujoco.mjtCamera.mjCAMERA_TRACKING, walk.trunk_id
    cam.distance, cam.elevation, cam.azimuth = 1.8, -20.0, 120.0
    opt = scene_option()
    path = Path(out) if out else run_dir / "play.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 1.0 / walk.ctrl.dt, size)
    steps = max(1, int(round(seconds / walk.ctrl.dt)))
    for _ in range(steps):
        cmd = walk.step()
        renderer.update_scene(walk.data, camera=cam, scene_option=opt)
        add_markers(renderer.scene, *marker_positions(walk, cmd))
        writer.write(cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR))
    writer.release()
    renderer.close()
    print(f"[vian_jax] play: {path} ({steps} frames)")
    return path


def play_viewer(run_dir: str | Path, seconds: float) -> None:
    """The walk live in ``mujoco.viewer`` (real time), for ``seconds`` or until the window closes."""
    import mujoco.viewer

    walk = _walk(Path(run_dir))
    with mujoco.viewer.launch_passive(walk.model, walk.data) as viewer:
        viewer.opt.geomgroup[3] = 1
        t_end = time.monotonic() + seconds
        while viewer.is_running() and time.monotonic() < t_end:
            tick = time.monotonic()
            cmd = walk.step()
            with viewer.lock():
                viewer.user_scn.ngeom = 0
                add_markers(viewer.user_scn, *marker_positions(walk, cmd))
            viewer.sync()
            time.sleep(max(0.0, walk.ctrl.dt - (time.monotonic() - tick)))


def main(argv: list[str] | None = None) -> None:
    """CLI entry point."""
    parser = argparse.ArgumentParser(prog="python -m vian_jax.play", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", help="a run folder written by python -m vian_jax.train")
    parser.add_argument("--seconds", type=float, default=10.0, help="how long to walk [s] (default 10)")
    parser.add_argument("--video", action="store_true", help="write the video even where a display exists")
    parser.add_argument("--out", default=None, help="video file (default RUN_DIR/play.mp4)")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir)
    if not (run_dir / "config.yaml").exists():
        parser.error(f"{run_dir}: no config.yaml (not a vian_jax run folder)")
    if os.environ.get("DISPLAY") and not args.video:
        play_viewer(run_dir, args.seconds)
    else:
        play_video(run_dir, args.seconds, args.out)


if __name__ == "__main__":
    main()
