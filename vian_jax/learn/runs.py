"""A run folder's parts, loaded the same way by training, evaluation, video, export, play and sim2sim.

What a run is made of, from its configuration (`TrainConfig`, RUN_DIR/config.yaml):

* its clip (`load_clip`, `clip_path`) and the reference built from it (`build_reference`), stored
  as RUN_DIR/reference.npz (`load_reference`);
* its environment: the task's env with the run's `env` overrides (`resolved_env`, `make_env`,
  `make_randomization_fn`; the evaluation's own settings: `eval_env`);
* its trained policy, RUN_DIR/policy/ (`load_policy`; the zero policy for variant x11);
* where an evaluation's results go (`results_path`);
* the compiled programs its commands reuse: JAX's persistent compilation cache in the run's
  `compilation_cache` folder (`use_compilation_cache`).

This module sits below the commands that use a run folder (vian_jax.learn.train, evaluate, video,
export, play, sim2sim) and imports none of them; importing it loads neither JAX nor MuJoCo (the
`--help` pages stay quick and quiet).
"""

from __future__ import annotations

import re
from pathlib import Path

from vian_jax import config as config_lib
from vian_jax.config import TrainConfig
from vian_jax.examples import clip_path

__all__ = ["build_reference", "clip_path", "env_eval_overrides", "eval_env", "load_clip", "load_config", "load_policy",
           "load_reference", "make_env", "make_randomization_fn", "resolved_env", "results_path", "use_compilation_cache", "zero_policy"]


def load_config(run_dir: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """RUN_DIR/config.yaml as a checked `TrainConfig`, with `key=value` `overrides` applied."""
    return config_lib.from_yaml(Path(run_dir) / "config.yaml", list(overrides))


def load_reference(run_dir: str | Path):
    """The run's reference, RUN_DIR/reference.npz."""
    from vian_jax.motion.reference import load_reference as load

    return load(Path(run_dir) / "reference.npz")


def build_reference(cfg: TrainConfig, figures_dir: Path | None = None, draw=None):
    """The run's reference from its clip, as its task builds it (`vian_jax.learn.tasks`: a gait's cycle by
    X-11 or raw, played by phase or in time; a backflip's key frames), with the figures of the
    reference in `figures_dir` when given (the folded cycle and the clip's series, for gaits).

    `draw(ref, details, figures_dir)` draws them (default `vian_jax.motion.plots.reference_figures`,
    at once); training passes one that draws them later (`vian_jax.learn.train.LaterFigures`)."""
    from vian_jax.learn import tasks
    from vian_jax.motion.keypoints import body_frame

    task = tasks.get(cfg.task)
    kp = load_clip(cfg)
    print(f"[vian_jax] {kp.summary()}", flush=True)
    ref, details = task.build_reference(cfg, body_frame(kp), kp)
    if figures_dir is not None:
        if draw is None:
            from vian_jax.motion import plots

            draw = plots.reference_figures
        draw(ref, details, figures_dir)
    return task.index_reference(ref, details, cfg)


def load_clip(cfg: TrainConfig):
    """The run's clip as cleaned `Keypoints`, read with the run's mapping, individual, fps and cleaning settings."""
    from vian_jax.motion.keypoints import load_keypoints

    return load_keypoints(
        clip_path(cfg.clip),
        mapping=cfg.mapping,
        individual=cfg.individual,
        fps=cfg.fps,
        likelihood_cutoff=cfg.likelihood_cutoff,
        max_gap=cfg.max_gap,
        image_height=cfg.image_height,
        skip_bad_rows=cfg.skip_bad_rows,
        source_software=cfg.source_software,
        frames=cfg.frames,
        period=cfg.period,
    )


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
    field, or a value no environment is built with (`base.check_config`), is a ValueError naming it
    (the CLI prints it as one error line).
    """
    from omegaconf import OmegaConf

    from vian_jax.learn import tasks
    from vian_jax.sim.envs import base

    env_cfg = tasks.default_config(cfg.task)
    if cfg.env:
        try:
            env_cfg = base.apply_overrides(env_cfg, dict(cfg.env), f"env ({cfg.task} task)")
        except KeyError as err:  # apply_overrides' KeyError: a bad input, not a bug
            raise ValueError(err.args[0]) from None
    base.check_config(env_cfg, "env")  # a value no env is built with (env.sim_dt=0), before the run folder exists
    return OmegaConf.to_container(OmegaConf.structured(env_cfg))


def make_env(cfg: TrainConfig, reference, randomize: bool | None = None, **extra):
    """The task's environment with the run's overrides; `randomize` (default cfg.randomize) switches every DR row."""
    from vian_jax.learn import tasks

    randomize = cfg.randomize if randomize is None else randomize
    overrides = _merge(dict(cfg.env), extra)
    if not randomize:
        overrides = _merge(overrides, {"randomization": {"enabled": False}})
    return tasks.make(cfg.task, reference=reference, **overrides)


def make_randomization_fn(env):
    """Brax's `randomization_fn(model, rng)` for the env's model rows, or None when its randomization is off."""
    return env.randomization_fn


def env_eval_overrides(env, ev) -> dict:
    """Environment settings for evaluation: the evaluation's corridor, where the env has one."""
    return _eval_overrides(getattr(env, "config", None), ev)


def _eval_overrides(env_cfg, ev) -> dict:
    return {"corridor_half_width": ev.corridor} if hasattr(env_cfg, "corridor_half_width") else {}


def eval_env(cfg: TrainConfig, reference, randomize: bool | None = None, env=None):
    """The env the run is evaluated in: its training env with the evaluation's corridor (where the
    task has one), randomized per `randomize` (default cfg.eval.randomize). `env`, the training env
    when the caller has it, is only read for which settings apply."""
    from vian_jax.learn import tasks

    env_cfg = tasks.default_config(cfg.task) if env is None else getattr(env, "config", None)
    randomize = cfg.eval.randomize if randomize is None else randomize
    return make_env(cfg, reference, randomize=randomize, **_eval_overrides(env_cfg, cfg.eval))


def zero_policy(action_size: int):
    """The open-loop X11 variant's policy: zero actions play the reference exactly."""
    import jax
    import jax.numpy as jnp

    def policy(obs, key):
        del key
        batch = jax.tree.leaves(obs)[0].shape[:-1]
        return jnp.zeros(batch + (action_size,)), {}

    return policy


def load_policy(run_dir: str | Path, env, cfg: TrainConfig):
    """The trained policy of `run_dir` (deterministic per cfg.eval), or the zero policy for variant x11.

    FileNotFoundError or ValueError naming RUN_DIR/policy/params.msgpack when it is missing or unreadable."""
    if cfg.variant == "x11":
        return zero_policy(env.action_size)
    from vian_jax.learn import policy

    params = policy.load_params(Path(run_dir) / "policy", env, cfg)
    return policy.make_jax_policy(params, env, cfg, deterministic=cfg.eval.deterministic)


def results_path(run_dir: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Path:
    """Where an evaluation of `run_dir` goes: eval.json, or eval_<overrides>.json when it has overrides."""
    if not overrides:
        return Path(run_dir) / "eval.json"
    slug = "_".join(re.sub(r"[^A-Za-z0-9.=-]+", "-", o).replace("=", "-") for o in overrides)
    return Path(run_dir) / f"eval_{slug}.json"


def use_compilation_cache(directory: str | None) -> Path | None:
    """Turns on JAX's persistent compilation cache in `directory` (`~` expanded; None or "" leaves JAX's
    setting alone). A second run of the same command then loads its compiled programs (the training
    epoch, the evaluation, X-11) from there instead of compiling them. Returns the folder in use."""
    if not directory:
        return None
    path = Path(directory).expanduser()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"compilation_cache={directory!r}: cannot make the folder ({err.strerror}); expected a"
                         " writable folder, or compilation_cache=null to compile without a cache") from None
    import jax

    previous = jax.config.jax_compilation_cache_dir
    if previous != str(path):
        jax.config.update("jax_compilation_cache_dir", str(path))
        if previous:  # a cache already opened elsewhere (a notebook) moves here
            from jax.experimental.compilation_cache import compilation_cache

            compilation_cache.reset_cache()
        # programs that compile in half a second are cached too (X-11's, the evaluation's small ones)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return path
