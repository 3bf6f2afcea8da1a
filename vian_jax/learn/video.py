"""Rollout videos: the robot (MuJoCo renderer, tracking camera) beside the animal's keypoints.

Rendering needs OpenGL: EGL (GPU machines, Mesa on CPU machines) or OSMesa, picked through
MUJOCO_GL (set it before importing mujoco; `egl` is tried when it is unset). Where no GL context
can be made, `rollout_video` prints why and returns None instead of failing the run.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import jax
import numpy as np

from vian_jax.config import TrainConfig, clip_label

PANEL = 360  #: height of each panel [px]
_BONES = ((0, 1), (0, 2), (0, 3), (1, 4), (1, 5))  # head-rump, head-front feet, rump-hind feet


def _mj_model(env):
    model = getattr(env, "mj_model", None)
    if model is None:
        model = env.sys.mj_model
    return model


def record_qpos(env, policy, seconds: float, seed: int = 0) -> np.ndarray:
    """Joint positions of one unrandomized trial, one row per control step."""
    steps = max(1, int(round(seconds / env.dt)))

    @jax.jit
    def run(key):
        state = env.reset(key)

        def step(s, k):
            action, _ = policy(s.obs, k)
            s = env.step(s, action)
            return s, s.pipeline_state.qpos

        _, qpos = jax.lax.scan(step, state, jax.random.split(key, steps))
        return qpos

    return np.asarray(run(jax.random.PRNGKey(seed)))


def animal_panel(xy: np.ndarray, width: int, height: int, label: str) -> np.ndarray:
    """Draws one frame of keypoints (6, 2) (head, rump, FR, FL, RR, RL; y up) on a white panel."""
    img = np.full((height, width, 3), 255, np.uint8)
    ok = np.all(np.isfinite(xy), axis=-1)
    if ok.any():
        pts = xy[ok]
        lo, hi = pts.min(0), pts.max(0)
        scale = 0.8 * min(width / max(hi[0] - lo[0], 1e-6), height / max(hi[1] - lo[1], 1e-6))
        centre = (lo + hi) / 2
        pix = np.stack([(xy[:, 0] - centre[0]) * scale + width / 2, height / 2 - (xy[:, 1] - centre[1]) * scale], -1)
        for a, b in _BONES:
            if ok[a] and ok[b]:
                cv2.line(img, tuple(int(v) for v in pix[a]), tuple(int(v) for v in pix[b]), (90, 90, 90), 2)
        colors = [(40, 40, 200), (200, 40, 40), (0, 150, 0), (0, 200, 200), (200, 0, 200), (200, 150, 0)]
        for i in np.flatnonzero(ok):
            cv2.circle(img, tuple(int(v) for v in pix[i]), 6, colors[i], -1)
    cv2.putText(img, label, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return img


#: Set when creating a renderer failed in this process; later videos go straight to a child process.
_NO_GL_HERE = False


def rollout_video(run_dir: str | Path, *, cfg: TrainConfig, env, reference, out_name: str = "rollout.mp4") -> Path | None:
    """Renders the run's policy for cfg.video_seconds beside the animal clip; returns the mp4 path.

    The rollout is one unrandomized trial: where `env` randomizes (the training env: each episode's
    latency and constant push), an unrandomized env of the same configuration is built for it, so
    that the training's video and a re-render (`python -m vian_jax.video`) show the same frames. The
    clip must be the one the run was trained on (`vian_jax.learn.runs.check_clip`). The video is written under a
    temporary name and renamed when complete (an interrupted render leaves the old file)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    from vian_jax.learn import runs

    global _NO_GL_HERE
    run_dir = Path(run_dir)
    rows = getattr(getattr(env, "config", None), "randomization", None)
    if rows is not None and rows.enabled:
        env = runs.make_env(cfg, reference, randomize=False)
    model = _mj_model(env)
    try:
        if _NO_GL_HERE:  # a second GL attempt after a failed one can abort the process (GLFW)
            raise RuntimeError("an earlier attempt in this process found no OpenGL context")
        renderer = mujoco.Renderer(model, PANEL, int(PANEL * 4 / 3))
    except Exception as err:  # noqa: BLE001 - no GL in this process: try a fresh one, else say so
        _NO_GL_HERE = True
        if _in_subprocess_allowed():
            return _render_in_subprocess(run_dir, out_name)
        print(f"[vian_jax] video skipped: no OpenGL context ({type(err).__name__}: {err}); set MUJOCO_GL=egl or osmesa")
        return None
    policy = runs.load_policy(run_dir, env, cfg)
    qpos = record_qpos(env, policy, cfg.video_seconds)
    runs.check_clip(run_dir, cfg)  # the animal drawn is the run's
    kp = runs.load_clip(cfg)
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = model.body("trunk").id if _has_body(model, "trunk") else 1
    cam.distance, cam.elevation, cam.azimuth = 1.6, -15.0, 90.0
    fps = 1.0 / float(env.dt)
    path = run_dir / out_name
    partial = path.with_name(f".{path.stem}.tmp{path.suffix}")  # (the suffix picks the container)
    writer = cv2.VideoWriter(str(partial), cv2.VideoWriter_fourcc(*"mp4v"), fps, (int(PANEL * 4 / 3) + PANEL, PANEL))
    n_clip = kp.xy.shape[0]
    try:
        for i, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            robot = cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR)
            t = i * float(env.dt)
            frame = int(t * kp.fps)
            frame = frame % n_clip if reference.periodic else min(frame, n_clip - 1)
            cv2.putText(robot, f"A1  t={t:5.2f}s", (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
            animal = animal_panel(kp.xy[frame], PANEL, PANEL, f"{clip_label(kp.source, 20)} frame {frame}")
            writer.write(np.concatenate([robot, animal], axis=1))
        writer.release()
        if not partial.is_file() or partial.stat().st_size == 0:
            raise OSError(f"{path}: OpenCV wrote no video (no mp4v encoder?); the old file, if any, is kept")
        partial.replace(path)
    finally:
        writer.release()
        renderer.close()
        partial.unlink(missing_ok=True)
    print(f"[vian_jax] video: {path} ({len(qpos)} frames)")
    return path


def _has_body(model, name: str) -> bool:
    try:
        model.body(name)
        return True
    except KeyError:
        return False


def _in_subprocess_allowed() -> bool:
    """MuJoCo picked its GL backend when first imported (in a notebook, often before MUJOCO_GL was
    set): a fresh child process with MUJOCO_GL=egl can still render. The child itself does not retry."""
    return os.environ.get("VIAN_VIDEO_CHILD") != "1"


def _render_in_subprocess(run_dir: Path, out_name: str) -> Path | None:
    import subprocess
    import sys

    # The parent may hold most of the GPU's memory: the child allocates as it goes.
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "VIAN_VIDEO_CHILD": "1",
           "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
    proc = subprocess.run([sys.executable, "-m", "vian_jax.video", str(run_dir), "--out", out_name, "--overwrite"], env=env,
                          capture_output=True, text=True)
    print(proc.stdout.strip())
    if proc.returncode != 0:
        print(f"[vian_jax] video skipped: rendering failed ({proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode})")
        return None
    path = run_dir / out_name
    return path if path.exists() else None


def main(argv: list[str] | None = None) -> None:
    """`python -m vian_jax.video RUN_DIR`: renders a run's rollout video again, beside the old one unless --overwrite."""
    import argparse

    os.environ.setdefault("MUJOCO_GL", "egl")
    from vian_jax import cli
    from vian_jax._compat import ensure_brax_compat
    from vian_jax.learn import runs

    cli.quiet_third_party()
    ensure_brax_compat()
    parser = argparse.ArgumentParser(prog="python -m vian_jax.video", description=(
        "Renders a run's policy (one unrandomized trial of video_seconds, as training's rollout.mp4) beside the animal's"
        " keypoints. The run folder's files are checked against its manifest first. A video already there is kept: the"
        " new one goes beside it (rollout.2.mp4, ...) unless --overwrite."))
    parser.add_argument("run_dir", help="a run folder written by python -m vian_jax.train")
    parser.add_argument("--out", default="rollout.mp4", help="the video's file name in the run folder (default rollout.mp4)")
    parser.add_argument("--overwrite", action="store_true", help="replace the video if it exists")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir)
    if not (run_dir / "config.yaml").exists():
        parser.error(f"{run_dir}: no config.yaml (not a vian_jax run folder)")
    with cli.cli_errors(ValueError, OSError):  # a damaged run file, a changed or missing clip: one line, exit 2
        cfg = runs.load_config(run_dir)
        runs.use_compilation_cache(cfg.compilation_cache)
        reference = runs.load_reference(run_dir)
        runs.check_clip(run_dir, cfg)
        out = runs.unused_path(run_dir / args.out, args.overwrite)
        if out != run_dir / args.out:
            print(f"[vian_jax] {run_dir / args.out} is kept (pass --overwrite to replace it): the video goes to {out}", flush=True)
        env = runs.make_env(cfg, reference, randomize=False)
        runs.load_policy(run_dir, env, cfg)  # its checks here, before rendering (which may run in a child process)
        written = rollout_video(run_dir, cfg=cfg, env=env, reference=reference, out_name=str(out.relative_to(run_dir)))
    if written is None:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
