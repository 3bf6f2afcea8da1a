"""`python -m vian_jax.train gait=horse`: clip -> reference -> Brax PPO -> evaluated, exported policy.

Hydra override syntax: `gait=dog`, `clip=path/to/file.csv mapping=superanimal_quadruped`,
`variant=rl|x11`, `task=backflip`, `preset=smoke`, `ppo.num_timesteps=2e7`, sweeps with
`-m gait=horse,dog seed=0,1,2`, and `resume=RUN_DIR` to continue a stopped run.

A run folder holds: config.yaml (the resolved configuration), reference.npz and its figures,
tb/ (TensorBoard), metrics.jsonl, checkpoints/ (orbax, optimizer state included), policy/ (final
parameters), policy_export.npz + policy_export.json (NumPy-only policy for the robot), policy.onnx +
policy_deploy.json (the deployed controller's file set, vian_jax.deploy), eval.json,
training.png and rollout.mp4.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import jax
import numpy as np

from vian_jax import config as config_lib
from vian_jax._compat import ensure_brax_compat
from vian_jax.config import TrainConfig


def _fmt_time(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f}s"
    m, s = divmod(int(round(seconds)), 60)
    if m < 60:
        return f"{m}m{s:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m"


def _fmt_num(x: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.2f}{unit}"
    return f"{x:.0f}"


def build_reference(cfg: TrainConfig, figures_dir: Path | None = None):
    """The run's reference from its clip: X-11 (variant vian/x11) or raw (variant rl/rl_folded); aperiodic for
    backflip. With `reference.index=time` (variant rl's default) the clip's own cycles in time
    (`reference.time_reference`); the figures show the folded cycle and the clip's series either way."""
    from vian_jax import reference as ref_lib
    from vian_jax.keypoints import body_frame

    kp = load_clip(cfg)
    print(f"[vian_jax] {kp.summary()}", flush=True)
    track = body_frame(kp)
    if cfg.task == "backflip":
        ref, details = ref_lib.build_aperiodic_reference(track, return_details=True)
    else:
        ref, details = ref_lib.build_reference(
            track, use_x11=config_lib.uses_x11(cfg), period=cfg.period, return_details=True
        )
        kp.check_gait_period(float(ref.period))
    if figures_dir is not None:
        from vian_jax import plots

        plots.reference_figures(ref, details, figures_dir)
    if cfg.task == "gait" and config_lib.reference_index(cfg) == "time":
        ref = ref_lib.time_reference(ref, details)
    return ref


def load_clip(cfg: TrainConfig):
    """The run's clip as cleaned `Keypoints`, read with the run's mapping, individual, fps and cleaning settings."""
    from vian_jax.keypoints import load_keypoints

    return load_keypoints(
        _clip_path(cfg.clip),
        mapping=cfg.mapping,
        individual=cfg.individual,
        fps=cfg.fps,
        likelihood_cutoff=cfg.likelihood_cutoff,
        max_gap=cfg.max_gap,
        image_height=cfg.image_height,
        skip_bad_rows=cfg.skip_bad_rows,
        source_software=cfg.source_software,
    )


def _clip_path(clip: str) -> Path:
    """The file of `clip`: a built-in clip's, or the path given (FileNotFoundError when there is none)."""
    from vian_jax import examples

    if clip in examples.NAMES:
        return examples.example_path(clip)
    path = Path(clip).expanduser()
    if not path.exists():
        raise FileNotFoundError(
            f"clip={clip!r}: no such file, and not a built-in clip (built-in: {', '.join(examples.NAMES)})"
        )
    return path


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def resolved_env(cfg: TrainConfig) -> dict:
    """Every field of the task's environment config, with the run's `env` overrides applied.

    Plain YAML values (tuples become lists); `cfg.randomize` is not applied (it stays its own
    switch). A new run's config.yaml records this instead of the overrides alone, so that the run
    keeps its physics step, rewards and ranges when a later version changes a default. An unknown
    field is a ValueError naming it (the CLI prints it as one error line).
    """
    from omegaconf import OmegaConf

    from vian_jax import envs
    from vian_jax.envs import base

    env_cfg = envs.default_config(cfg.task)
    if cfg.env:
        try:
            env_cfg = base.apply_overrides(env_cfg, dict(cfg.env), f"env ({cfg.task} task)")
        except KeyError as err:  # apply_overrides' KeyError: a bad input, not a bug
            raise ValueError(err.args[0]) from None
    return OmegaConf.to_container(OmegaConf.structured(env_cfg))


def make_env(cfg: TrainConfig, reference, randomize: bool | None = None, **extra):
    """The task's environment with the run's overrides; `randomize` (default cfg.randomize) switches every DR row."""
    from vian_jax import envs

    randomize = cfg.randomize if randomize is None else randomize
    overrides = _merge(dict(cfg.env), extra)
    if not randomize:
        overrides = _merge(overrides, {"randomization": {"enabled": False}})
    return envs.make(cfg.task, reference=reference, **overrides)


def make_randomization_fn(env):
    """Brax's `randomization_fn(model, rng)` for the env's model rows, or None when its randomization is off."""
    return env.randomization_fn


class RunLogger:
    """Terminal progress, TensorBoard scalars and metrics.jsonl for one run."""

    def __init__(self, run_dir: Path, total_steps: int):
        from tensorboardX import SummaryWriter

        import logging

        logging.getLogger("absl").setLevel(logging.WARNING)  # orbax's per-save INFO lines
        self.run_dir = run_dir
        self.total_steps = total_steps
        self.writer = SummaryWriter(str(run_dir / "tb"))
        self.jsonl = open(run_dir / "metrics.jsonl", "a")
        self.t_start = time.perf_counter()

    def compiled(self, seconds: float) -> None:
        print(f"[vian_jax] compiled the training epoch in {seconds:.1f} s", flush=True)
        self.writer.add_scalar("time/compile_s", seconds, 0)

    def epoch(self, report) -> None:
        m = report.metrics
        reward = m.get("episode/sum_reward", float("nan"))
        pct = 100.0 * report.env_steps / max(report.total_env_steps, 1)
        print(
            f"[vian_jax] epoch {report.epoch:>3}  steps {_fmt_num(report.env_steps)}/{_fmt_num(report.total_env_steps)}"
            f" ({pct:4.1f}%)  {_fmt_num(report.steps_per_second)} steps/s  episode reward {reward:8.2f}"
            f"  len {m.get('episode/length', float('nan')):6.1f}  reward/step {m.get('rollout/reward_per_step', float('nan')):6.3f}"
            f"  training ETA {'<1s' if 0 < report.eta_seconds < 1 else _fmt_time(report.eta_seconds)}",
            flush=True,
        )
        for k, v in m.items():
            if math.isfinite(v):
                self.writer.add_scalar(k, v, report.env_steps)
        self.writer.add_scalar("training/sps", report.steps_per_second, report.env_steps)
        self.writer.flush()
        row = {"epoch": report.epoch, "env_steps": report.env_steps, "seconds": report.seconds,
               "sps": report.steps_per_second, "wall": time.perf_counter() - self.t_start, **m}
        self.jsonl.write(json.dumps(row) + "\n")
        self.jsonl.flush()

    def close(self) -> None:
        self.writer.close()
        self.jsonl.close()


def _prepare_run_dir(cfg: TrainConfig) -> tuple[TrainConfig, Path]:
    if cfg.resume:
        run_dir = Path(cfg.resume)
        stored = run_dir / "config.yaml"
        if not stored.exists():
            raise FileNotFoundError(f"resume={cfg.resume!r}: {stored} not found (not a vian_jax run folder)")
        cfg = config_lib.replace(config_lib.from_yaml(stored), resume=str(run_dir))
        return cfg, run_dir
    run_dir = Path(cfg.run_dir or config_lib.default_run_dir(cfg))
    if run_dir.exists() and any(p.name != ".hydra" for p in run_dir.iterdir()):
        raise FileExistsError(f"run_dir={str(run_dir)!r} exists and is not empty; choose another or pass resume={run_dir}")
    env = resolved_env(cfg)  # an unknown env field is refused before the folder exists
    run_dir.mkdir(parents=True, exist_ok=True)
    cfg = config_lib.replace(cfg, run_dir=str(run_dir), env=env)
    (run_dir / "config.yaml").write_text(config_lib.to_yaml(cfg))
    return cfg, run_dir


def run(cfg: TrainConfig) -> Path:
    """Runs the whole job for `cfg` and returns the run folder."""
    from vian_jax import evaluate as eval_lib
    from vian_jax import export, ppo
    from vian_jax.reference import load_reference, save_reference

    from vian_jax import distributed

    ensure_brax_compat()
    config_lib.validate(cfg)
    distributed.initialize(cfg.distributed)
    cfg, run_dir = _prepare_run_dir(cfg)
    t0 = time.perf_counter()
    print(f"[vian_jax] run folder {run_dir}  (jax {jax.__version__}, {jax.device_count()} x {jax.devices()[0].device_kind})", flush=True)

    ref_path = run_dir / "reference.npz"
    if ref_path.exists():
        reference = load_reference(ref_path)
    else:
        reference = build_reference(cfg, figures_dir=run_dir / "figures")
        save_reference(reference, ref_path)
    env = make_env(cfg, reference)

    if cfg.variant == "x11":
        print("[vian_jax] variant=x11: the X-11 reference is played open loop; no training", flush=True)
    else:
        logger = RunLogger(run_dir, cfg.ppo.num_timesteps)
        try:
            result = ppo.train(
                env,
                cfg.ppo,
                seed=cfg.seed,
                randomization_fn=make_randomization_fn(env),
                checkpoint_dir=run_dir / "checkpoints",
                resume=bool(cfg.resume),
                on_epoch=logger.epoch,
                on_compile=logger.compiled,
            )
        finally:
            logger.close()
        export.save_params(run_dir / "policy", result.params, env)
        export.export_numpy_policy(run_dir, result.params, env, cfg)
        try:
            export.export_deploy(run_dir, result.params, env, cfg)
        except ImportError as err:  # the deploy extra (jax2onnx) is optional where training runs
            print(f"[vian_jax] policy.onnx not written ({err}); pip install -e '.[deploy]', then python -m vian_jax.export {run_dir}",
                  flush=True)
        from vian_jax import training_plots

        training_plots.training_curves(run_dir / "metrics.jsonl", run_dir / "training.png")
        print(f"[vian_jax] trained {_fmt_num(result.env_steps)} steps in {_fmt_time(time.perf_counter() - t0)} (wall, compile included)", flush=True)

    if not distributed.is_main_process():
        return run_dir
    results = eval_lib.evaluate(run_dir, cfg=cfg, env=env, reference=reference)
    print(eval_lib.format_table(results), flush=True)
    print(f"[vian_jax] evaluated policy after {_fmt_time(time.perf_counter() - t0)} (eval.json)", flush=True)
    if cfg.video:
        from vian_jax import video

        video.rollout_video(run_dir, cfg=cfg, env=env, reference=reference)
    print(f"[vian_jax] done in {_fmt_time(time.perf_counter() - t0)}: {run_dir}", flush=True)
    return run_dir


def main(argv: list[str] | None = None) -> None:
    """Hydra entry point (`python -m vian_jax.train key=value ...`)."""
    import os

    import hydra

    from vian_jax import cli

    # Rollout videos render headless; MuJoCo picks its OpenGL backend when first imported.
    os.environ.setdefault("MUJOCO_GL", "egl")
    cli.quiet_third_party()
    config_lib.register()
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    if "--help" in sys.argv[1:] or "-h" in sys.argv[1:]:  # our fields and their docstrings, not Hydra's page
        print(cli.train_help([a for a in sys.argv[1:] if a not in ("--help", "-h")]))
        return
    sys.argv = [sys.argv[0], *config_lib.env_overrides(sys.argv[1:])]

    @hydra.main(version_base=None, config_path="conf", config_name="config")
    def _main(node) -> None:
        from hydra.core.hydra_config import HydraConfig

        cfg = config_lib.to_object(node)
        if not cfg.resume and cfg.run_dir is None:
            cfg = config_lib.replace(cfg, run_dir=HydraConfig.get().runtime.output_dir)
        try:
            run(cfg)
            if HydraConfig.get().runtime.choices.get("preset") == "smoke":
                print(cli.smoke_note(cfg), flush=True)
        except Exception as err:  # noqa: BLE001 - a clear message, non-zero exit
            from vian_jax.ppo import TrainingDivergedError

            if isinstance(err, (TrainingDivergedError, FileExistsError, FileNotFoundError, ValueError)):
                print(f"[vian_jax] error: {err}", file=sys.stderr, flush=True)
                sys.exit(1)
            raise

    _main()


if __name__ == "__main__":
    main()
