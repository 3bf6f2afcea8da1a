"""`python -m vian_jax.play RUN_DIR`: the deployed policy in the MuJoCo C engine, its reference beside it.

The robot is :class:`vian_jax.learn.sim2sim.Walk`: the run's deployed controller (policy.onnx through
`vian_jax.sim.deploy`; a gait's :class:`~vian_jax.sim.deploy.Controller`, a backflip's
:class:`~vian_jax.tasks.backflip.controller.BackflipController`) driving the full-collision model through MuJoCo
sensors, unrandomized, as in the C-engine evaluation. What is drawn beside it, and for how long it
plays, is the run's task's (``Task.play``, a `vian_jax.tasks.base.Play`), 0.6 m to the robot's
left (``PLAY_SIDE_OFFSET``), following its trunk:

* a gait (10 s): four spheres play the animal's reference feet at the controller's phase (nominal
  stance + f_i(phase), the zero action's foot targets, at the start height); small spheres on the
  robot mark the feet it is commanded to;
* a backflip (the C-engine trial: the nominal plan, ``success.hold_time`` and 1 s): a translucent
  ghost of the trunk (the model's trunk box) pitched by the reference angle beta_ref on the env's
  clock (``reward.reference_clock``: the elapsed time over ``plan.time_scale``, or the key-frame
  clock), with an orange pointer (a rod and a ball at its tip) along its nose and a purple one along
  its back; a half-opaque orange pointer along the robot's own nose compares the two.

Where a display exists, ``mujoco.viewer`` shows it live (``--video`` forces a file instead).
Headless, it renders RUN_DIR/play.mp4 (one frame per control period, the camera on the middle of
the robot and its reference, from the front right) with MuJoCo's offscreen renderer, through EGL
unless MUJOCO_GL says otherwise (as training's video); where no OpenGL context can be made it
stops with one ``[vian_jax] error:`` line naming the backend tried, exit code 2, and writes no file.
``--seconds`` replaces the task's length.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np


def add_markers(scene, markers) -> None:
    """Appends ``markers`` (`vian_jax.tasks.base.Marker`s) to an ``MjvScene`` as user geoms, as many as it holds."""
    import mujoco

    for m in markers:
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], getattr(mujoco.mjtGeom, f"mjGEOM_{m.kind.upper()}"),
                            np.asarray(m.size, np.float64), np.asarray(m.pos, np.float64),
                            np.asarray(m.mat, np.float64).reshape(-1), np.asarray(m.rgba, np.float32))
        scene.ngeom += 1


def scene_option():
    """Shows geom group 3: the full-collision model's body shapes and feet live there (a1_full.xml)."""
    import mujoco

    opt = mujoco.MjvOption()
    opt.geomgroup[3] = 1
    return opt


def player_task(run_dir: str | Path):
    """The run's configuration and task (`vian_jax.tasks.base.Task`); ValueError naming the run
    folder and the field when the task has no player or no deployed controller."""
    from vian_jax import tasks
    from vian_jax.learn import runs

    cfg = runs.load_config(Path(run_dir))
    task = tasks.get(cfg.task)
    if task.play is None or task.deploy_spec is None:
        raise ValueError(f"{Path(run_dir) / 'config.yaml'}: task {cfg.task!r} has nothing to play (its Task.play or"
                         f" deploy_spec in its vian_jax/tasks/<task>/record.py is None)")
    return cfg, task


def player(run_dir: str | Path, seconds: float | None = None):
    """``(walk, markers, steps)``: the run's deployed controller in the C engine (a
    `vian_jax.learn.sim2sim.Walk`, unrandomized), its task's ``markers(walk, cmd, step)``
    (`vian_jax.tasks.base.Play`) and the control periods to play (``seconds``, default the task's)."""
    from vian_jax.learn import export, sim2sim

    run_dir = Path(run_dir)
    cfg, task = player_task(run_dir)
    export.ensure_deploy_files(run_dir)  # checked against the run's manifest, or written from the checked policy
    env_cfg = sim2sim.env_config(cfg)
    setup = sim2sim.TrialSetup(fields={}, latency_substeps=0, force=np.zeros(3))
    walk = sim2sim.Walk(run_dir, env_cfg.scene, setup)
    markers = task.play.markers(run_dir, env_cfg, walk)
    seconds = task.play.seconds(env_cfg, walk) if seconds is None else seconds
    return walk, markers, max(1, int(round(seconds / walk.ctrl.dt)))


def _camera(walk, cam) -> None:
    """Points the video's camera at the middle of the robot and its reference, from the front right."""
    from vian_jax.tasks.base import PLAY_SIDE_OFFSET

    cam.lookat[:] = walk.data.xpos[walk.trunk_id] + 0.5 * np.asarray(PLAY_SIDE_OFFSET)


class NoOpenGLError(RuntimeError):
    """No OpenGL context for MuJoCo's offscreen renderer (the message names the backend and what it needs)."""


def play_video(run_dir: str | Path, seconds: float | None = None, out: str | Path | None = None,
               size: tuple[int, int] = (640, 480)) -> Path:
    """Renders the play to an mp4 (default RUN_DIR/play.mp4), one frame per control period, for
    ``seconds`` (default the task's: a gait 10 s, a flip its C-engine trial); NoOpenGLError where
    no OpenGL context can be made (nothing written)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2
    import mujoco

    run_dir = Path(run_dir)
    walk, markers, steps = player(run_dir, seconds)
    try:
        renderer = mujoco.Renderer(walk.model, size[1], size[0])
    except Exception as err:  # noqa: BLE001 - MuJoCo's GL back ends fail in many ways
        backend = os.environ.get("MUJOCO_GL", "glfw")
        raise NoOpenGLError(
            f"play: no video, no OpenGL context with MUJOCO_GL={backend} ({type(err).__name__}: {' '.join(str(err).split())[:200]});"
            " egl needs an NVIDIA or Mesa EGL driver (libEGL), osmesa needs libOSMesa; with a display, leave MUJOCO_GL"
            " unset to watch it in mujoco.viewer"
        ) from None
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation, cam.azimuth = 1.8, -12.0, 135.0
    opt = scene_option()
    path = Path(out) if out else run_dir / "play.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 1.0 / walk.ctrl.dt, size)
    for step in range(1, steps + 1):
        cmd = walk.step()
        _camera(walk, cam)
        renderer.update_scene(walk.data, camera=cam, scene_option=opt)
        add_markers(renderer.scene, markers(walk, cmd, step))
        writer.write(cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR))
    writer.release()
    renderer.close()
    print(f"[vian_jax] play: {path} ({steps} frames)")
    return path


def play_viewer(run_dir: str | Path, seconds: float | None = None) -> None:
    """The play live in ``mujoco.viewer`` (real time), for ``seconds`` (default the task's) or until the window closes."""
    import mujoco.viewer

    walk, markers, steps = player(run_dir, seconds)
    with mujoco.viewer.launch_passive(walk.model, walk.data) as viewer:
        viewer.opt.geomgroup[3] = 1
        for step in range(1, steps + 1):
            if not viewer.is_running():
                break
            tick = time.monotonic()
            cmd = walk.step()
            with viewer.lock():
                viewer.user_scn.ngeom = 0
                add_markers(viewer.user_scn, markers(walk, cmd, step))
            viewer.sync()
            time.sleep(max(0.0, walk.ctrl.dt - (time.monotonic() - tick)))


def main(argv: list[str] | None = None) -> None:
    """CLI entry point."""
    parser = argparse.ArgumentParser(prog="python -m vian_jax.play", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", help="a run folder written by python -m vian_jax.train")
    parser.add_argument("--seconds", type=float, default=None,
                        help="how long to play [s] (default: a gait 10 s, a backflip the plan, its hold time and 1 s)")
    parser.add_argument("--video", action="store_true", help="write the video even where a display exists")
    parser.add_argument("--out", default=None, help="video file (default RUN_DIR/play.mp4)")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir)
    if not (run_dir / "config.yaml").exists():
        parser.error(f"{run_dir}: no config.yaml (not a vian_jax run folder)")
    try:
        player_task(run_dir)
    except (KeyError, ValueError) as err:
        parser.error(str(err.args[0]))
    from vian_jax import cli

    with cli.cli_errors(NoOpenGLError, ImportError, OSError, ValueError):  # a damaged run file: one line
        if cli.has_display() and not args.video:
            play_viewer(run_dir, args.seconds)
        else:
            if not args.video:  # say why no window opens
                print("[vian_jax] play: no display here (DISPLAY and WAYLAND_DISPLAY unset), so no window: it writes a"
                      " video instead", flush=True)
            play_video(run_dir, args.seconds, args.out)


if __name__ == "__main__":
    main()
