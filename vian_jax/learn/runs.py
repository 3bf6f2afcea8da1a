"""A run folder's parts, loaded the same way by training, evaluation, video, export, play and sim2sim.

What a run is made of, from its configuration (`TrainConfig`, RUN_DIR/config.yaml):

* its clip (`load_clip`, `clip_path`) and the reference built from it (`build_reference`), stored
  as RUN_DIR/reference.npz (`load_reference`);
* its environment: the run's `env` resolved once into the task's config dataclass
  (`resolved_env`, where the run is prepared: `prepare`, by `load_config` and training), then the
  env built from that object (`make_env`, `make_randomization_fn`; the evaluation's env, as its task
  sets it: `eval_env`); its evaluation protocol likewise (`eval` into the task's `eval_class`:
  `resolved_eval`);
* its trained policy, RUN_DIR/policy/ (`load_params`, `load_policy`; the zero policy for variant x11);
* where an evaluation's results go (`results_path`, `unused_path`: a new name beside a file that is
  there), and what an evaluation may change (`check_eval_overrides`);
* the manifest that vouches for its files (`record_files`, `verify_files`, `file_hashes`):
  RUN_DIR/vian_manifest.json, the size and SHA-256 of config.yaml, reference.npz, the policy and the
  robot's file set, written by the command that writes them (as each checkpoint's, by the same code:
  vian_jax.learn.checkpoints) and checked by every loader here before it uses a file;
* the compiled programs its commands reuse: JAX's persistent compilation cache in the run's
  `compilation_cache` folder (`use_compilation_cache`).

This module sits below the commands that use a run folder (vian_jax.learn.train, evaluate, video,
export, play, sim2sim) and imports none of them; importing it loads neither JAX nor MuJoCo (the
`--help` pages stay quick and quiet).
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

from vian_jax import config as config_lib
from vian_jax.config import TrainConfig
from vian_jax.examples import clip_path

__all__ = ["RUN_FILES", "RunFileDamaged", "build_reference", "check_clip", "check_eval_overrides", "clip_path", "eval_env", "file_hashes",
           "load_clip", "load_config", "load_params", "load_policy", "load_reference", "make_env", "make_randomization_fn", "prepare",
           "record_files", "recorded_clip", "resolved_env", "resolved_eval", "results_path", "unused_path", "use_compilation_cache",
           "verify_files", "zero_policy"]

#: The files of a run folder that its manifest vouches for, as written by training (and export): what
#: evaluate, video, export, play and the C engine read.
POLICY_FILES = ("policy/params.msgpack", "policy/network.json")
RUN_FILES = ("config.yaml", "reference.npz", *POLICY_FILES)

#: What an evaluation may change of the run's configuration: how it is evaluated, not what its policy
#: was trained on (clip, reading, reference, variant, seed, network and PPO settings).
EVAL_OVERRIDE_KEYS = ("eval.*", "env.*", "randomize", "compilation_cache")


class RunFileDamaged(ValueError):
    """A run folder's file differs from its manifest, or its policy does not fit its configuration (the message names it)."""


def record_files(run_dir: str | Path, *names: str, clip: TrainConfig | None = None, create: bool = False) -> Path | None:
    """Records the size and SHA-256 of `names` (paths in the run folder) in RUN_DIR/vian_manifest.json,
    beside the entries already there (written through a temporary file and a rename), and with
    `clip` (the run's configuration) those of the run's clip file (`recorded_clip`); returns its
    path. A folder without one gets none unless `create` (a new run's first file): a folder that
    predates the manifest stays unverified as a whole rather than vouching for a part (None)."""
    from vian_jax.learn import checkpoints

    run_dir = Path(run_dir)
    if not create and not (run_dir / checkpoints.MANIFEST_FILE).is_file():
        return None
    sources = None
    if clip is not None:
        path = Path(clip_path(clip.clip)).resolve()
        sources = {"clip": {"path": str(path), **checkpoints.file_entry(path)}}
    return checkpoints.write_manifest(run_dir, names, sources=sources)


def recorded_clip(run_dir: str | Path) -> dict | None:
    """The run's clip file as its manifest records it ({path, size, sha256}), or None (a folder that
    predates the manifest, or a run that read no clip)."""
    from vian_jax.learn import checkpoints

    run_dir = Path(run_dir)
    if not (run_dir / checkpoints.MANIFEST_FILE).is_file():
        return None
    return checkpoints.read_manifest(run_dir, RunFileDamaged)["sources"].get("clip")


def check_clip(run_dir: str | Path, cfg: TrainConfig) -> Path:
    """The run's clip file (config.yaml's clip=), checked against the run's manifest; FileNotFoundError
    when it is gone, RunFileDamaged when it changed since the run was trained (what is drawn from it,
    the video's animal, would not be the run's). A folder that predates the manifest: only its presence."""
    from vian_jax.learn import checkpoints

    recorded = recorded_clip(run_dir)
    try:
        path = Path(clip_path(cfg.clip))
    except FileNotFoundError:
        where = recorded["path"] if recorded else cfg.clip
        raise FileNotFoundError(f"{where}: the run's clip (config.yaml's clip={cfg.clip}) is gone; restore the file the run"
                                " was trained on") from None
    if recorded is not None and checkpoints.file_entry(path) != {k: recorded.get(k) for k in ("size", "sha256")}:
        raise RunFileDamaged(f"{path}: the run's clip (config.yaml's clip={cfg.clip}) changed since the run was trained (its"
                             f" size or SHA-256 differs from the one in {Path(run_dir) / checkpoints.MANIFEST_FILE});"
                             " restore the file the run was trained on")
    return path


def verify_files(run_dir: str | Path, *names: str, note: bool = False) -> bool:
    """Checks each of `names` against RUN_DIR/vian_manifest.json; a RunFileDamaged naming the first
    that is missing, cut, changed or unlisted. A folder without a manifest (written before it
    existed) cannot be checked: False, and with `note` one line says so. True when all match."""
    from vian_jax.learn import checkpoints

    run_dir = Path(run_dir)
    if not (run_dir / checkpoints.MANIFEST_FILE).is_file():
        if note:
            print(f"[vian_jax] {run_dir} predates the run folder's manifest ({checkpoints.MANIFEST_FILE}): its config.yaml, reference.npz"
                  " and policy cannot be verified; used as they are", flush=True)
        return False
    checkpoints.verify_manifest(run_dir, names, error=RunFileDamaged)
    return True


def file_hashes(run_dir: str | Path, names: tuple[str, ...] = RUN_FILES) -> dict[str, str]:
    """{name: SHA-256} of those of `names` that exist in the run folder (what an evaluation used)."""
    from vian_jax.learn import checkpoints

    run_dir = Path(run_dir)
    return {name: checkpoints.file_digest(run_dir / name) for name in names if (run_dir / name).is_file()}


def load_config(run_dir: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """RUN_DIR/config.yaml, checked against the run's manifest (:func:`verify_files`; a folder that
    predates it is named in one line), as a checked `TrainConfig`, with `key=value` `overrides`
    applied and its `env` and `eval` resolved (:func:`prepare`); a field its task has not (an
    override's, or one that an older version recorded) is a ValueError naming the file and the field."""
    path = Path(run_dir) / "config.yaml"
    verify_files(run_dir, "config.yaml", note=True)
    cfg = config_lib.from_yaml(path, list(overrides))
    try:
        return prepare(cfg)
    except ValueError as err:  # a field the run's task has not: name the file it came from
        text = str(err)
        raise ValueError(text if text.startswith(str(path)) else f"{path}: {text}") from None


def load_reference(run_dir: str | Path):
    """The run's reference, RUN_DIR/reference.npz, checked against the run's manifest (:func:`verify_files`)."""
    from vian_jax.motion.reference import load_reference as load

    verify_files(run_dir, "reference.npz")
    return load(Path(run_dir) / "reference.npz")


def build_reference(cfg: TrainConfig, figures_dir: Path | None = None, draw=None):
    """The run's reference from its clip, as its task builds it (`vian_jax.tasks`: a gait's cycle by
    X-11 or raw, played by phase or in time; a backflip's key frames), with the figures of the
    reference in `figures_dir` when given (the folded cycle and the clip's series, for gaits). Prints
    the clip's report and the reference's summary (`describe`: a gait's period, duty factors and
    footfall order, with its warnings; a warning that summary shows is not raised again).

    `draw(ref, details, figures_dir)` draws them (default `vian_jax.motion.plots.reference_figures`,
    at once); training passes one that draws them later (`vian_jax.learn.train.LaterFigures`)."""
    from vian_jax import tasks
    from vian_jax.motion.keypoints import body_frame

    import warnings

    from vian_jax.motion.reference import describe

    task = tasks.get(cfg.task)
    kp = load_clip(cfg)
    print(f"[vian_jax] {kp.summary()}", flush=True)
    with warnings.catch_warnings(record=True) as caught:  # said below, unless the summary shows them
        ref, details = task.build_reference(cfg, body_frame(kp), kp)
    summary = describe(ref)
    for w in caught:
        if str(w.message).partition(": ")[2] not in summary:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    print(f"[vian_jax] {summary}", flush=True)  # period, duty factors, footfall order (gaits)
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


def resolved_env(cfg: TrainConfig):
    """The run's environment configuration: its task's config dataclass (`Task.config_class`).

    `cfg.env` itself where it is one already (a prepared run: :func:`prepare`); else `cfg.env` holds
    fields (the command line's `env.KEY=VALUE`, or the full record of a config.yaml) and they are
    applied to the task's defaults here, the one place that reads them. `cfg.randomize` is not
    applied (it stays its own switch). An unknown field is a ValueError naming it (the CLI prints
    it as one error line); another task's config object is a TypeError. The run's task is checked
    first (`vian_jax.tasks.for_run`: a registered name, a reference index it plays by).
    """
    from vian_jax import tasks
    from vian_jax.sim.envs import base

    config_class = tasks.for_run(cfg).config_class
    if isinstance(cfg.env, config_class):
        return cfg.env
    if dataclasses.is_dataclass(cfg.env):
        raise TypeError(f"vian_jax/learn/runs.py resolved_env: task={cfg.task} expects env as a {config_class.__name__},"
                        f" got a {type(cfg.env).__name__}")
    try:  # apply_overrides' KeyError is a bad input, not a bug
        env_cfg = base.apply_overrides(config_class(), dict(cfg.env or {}), f"env ({cfg.task} task)")
    except KeyError as err:
        raise ValueError(err.args[0]) from None
    base.check_config(env_cfg, "env")  # a value no env is built with (env.sim_dt=0), before the run folder exists
    return env_cfg


def resolved_eval(cfg: TrainConfig):
    """The run's evaluation protocol: its task's protocol dataclass (`Task.eval_class`, an
    `EvalConfig`), checked (`EvalConfig.check`).

    `cfg.eval` itself where it is one already (a prepared run); else `cfg.eval` holds fields (the
    command line's `eval.KEY=VALUE`, a preset's, or the full record of a config.yaml), applied to the
    task's defaults here, the one place that reads them, each converted to its field's type. A field
    the task's protocol lacks (`eval.distance` of a backflip) or a bad value is a ValueError naming
    it; another task's protocol object is a TypeError."""
    from vian_jax import tasks

    eval_class = tasks.for_run(cfg).eval_class or config_lib.EvalConfig
    if type(cfg.eval) is eval_class:  # exactly: another task's protocol may be a subclass of the shared one
        ev = cfg.eval
    elif dataclasses.is_dataclass(cfg.eval):
        raise TypeError(f"vian_jax/learn/runs.py resolved_eval: task={cfg.task} expects eval as a {eval_class.__name__},"
                        f" got a {type(cfg.eval).__name__}")
    else:
        ev = config_lib.typed_fields(eval_class, cfg.eval, "eval", f"task={cfg.task}'s evaluation ({eval_class.__name__})")
    ev.check("eval")
    return ev


def prepare(cfg: TrainConfig) -> TrainConfig:
    """`cfg` with its `env` and `eval` resolved into the task's dataclasses (:func:`resolved_env`,
    :func:`resolved_eval`), as a run passes it on: to the env, the evaluation, export and video.
    config.yaml records every field of both (`vian_jax.config.to_yaml`), so that a run keeps its
    physics step, rewards, ranges and protocol when a later version changes a default."""
    return config_lib.replace(cfg, env=resolved_env(cfg), eval=resolved_eval(cfg))


def make_env(cfg: TrainConfig, reference, randomize: bool | None = None):
    """The task's environment for the run's env config; `randomize` (default cfg.randomize) switches every DR row."""
    from vian_jax import tasks

    env_cfg = resolved_env(cfg)
    if not (cfg.randomize if randomize is None else randomize):
        env_cfg = dataclasses.replace(env_cfg, randomization=dataclasses.replace(env_cfg.randomization, enabled=False))
    return tasks.make(cfg.task, reference=reference, config=env_cfg)


def make_randomization_fn(env):
    """Brax's `randomization_fn(model, rng)` for the env's model rows, or None when its randomization is off."""
    return env.randomization_fn


def eval_env(cfg: TrainConfig, reference, randomize: bool | None = None, env=None):
    """The env the run is evaluated in: the run's env config as its task's evaluation sets it
    (`Task.eval_env_config`, e.g. the gait's corridor from `cfg.eval`), randomized per `randomize`
    (default cfg.eval.randomize). `env`, the training env where the caller has it, is not needed:
    the evaluation's env follows from `cfg` alone."""
    from vian_jax import tasks

    ev = resolved_eval(cfg)
    env_cfg = tasks.get(cfg.task).eval_env_config(resolved_env(cfg), ev)
    randomize = ev.randomize if randomize is None else randomize
    return make_env(config_lib.replace(cfg, env=env_cfg), reference, randomize=randomize)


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

    Its files are checked against the run's manifest first (:func:`verify_files`), its parameters
    after (`vian_jax.learn.policy.load_params`: finite, of the network `cfg` and `env` imply).
    FileNotFoundError or ValueError naming RUN_DIR/policy/params.msgpack when it is missing or unreadable."""
    if cfg.variant == "x11":
        return zero_policy(env.action_size)
    from vian_jax.learn import policy

    return policy.make_jax_policy(load_params(run_dir, env, cfg), env, cfg, deterministic=resolved_eval(cfg).deterministic)


def load_params(run_dir: str | Path, env, cfg: TrainConfig) -> tuple:
    """The trained policy's parameters, RUN_DIR/policy/: its files checked against the run's manifest
    (:func:`verify_files`), then its values and shapes (`vian_jax.learn.policy.load_params`)."""
    from vian_jax.learn import policy

    if (Path(run_dir) / POLICY_FILES[0]).is_file():  # (a missing one: load_params says so)
        verify_files(run_dir, *POLICY_FILES)
    return policy.load_params(Path(run_dir) / "policy", env, cfg)


def results_path(run_dir: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Path:
    """Where an evaluation of `run_dir` goes: eval.json, or eval_<overrides>.json when it has overrides."""
    if not overrides:
        return Path(run_dir) / "eval.json"
    slug = "_".join(re.sub(r"[^A-Za-z0-9.=-]+", "-", o).replace("=", "-") for o in overrides)
    return Path(run_dir) / f"eval_{slug}.json"


def unused_path(path: str | Path, overwrite: bool = False) -> Path:
    """`path` itself when it is free or `overwrite`; else the first free name beside it with a number
    before the suffix (eval.json -> eval.2.json, rollout.mp4 -> rollout.2.mp4): a command never
    replaces a result it was not asked to replace."""
    path = Path(path)
    if overwrite or not path.exists():
        return path
    n = 2
    while (candidate := path.with_name(f"{path.stem}.{n}{path.suffix}")).exists():
        n += 1
    return candidate


def check_eval_overrides(run_dir: str | Path, overrides: list[str] | tuple[str, ...]) -> None:
    """ValueError naming each override of `overrides` that would change what the run's policy was
    trained on (anything but :data:`EVAL_OVERRIDE_KEYS`): its results would carry the run's label
    (clip, variant, seed) while measuring something else."""
    from vian_jax.learn import rundir

    refused = [rundir.override_key(o) for o in overrides if not rundir.key_matches(rundir.override_key(o), EVAL_OVERRIDE_KEYS)]
    if refused:
        raise ValueError(f"{', '.join(refused)}: cannot change for an evaluation: the policy in {Path(run_dir) / 'policy'} was"
                         f" trained with the values in {Path(run_dir) / 'config.yaml'}, and its results would carry that"
                         f" run's label; an evaluation may change {', '.join(EVAL_OVERRIDE_KEYS)}; train a new run to change"
                         " the others")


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


def write_results(results: dict, out: str | Path) -> Path:
    """Writes an evaluation's `results` to `out` (eval.json, eval_engine-mujoco.json, ...) and, where the
    task draws one (`Task.trials_figure`), the figure of its trials beside it (``<out stem>_trials.png``);
    a figure that fails is one line, the results stay. Returns `out`."""
    from vian_jax import tasks
    from vian_jax.learn import rundir

    out = Path(out)
    rundir.write_text_atomic(out, json.dumps(results, indent=2, default=_json_default))  # never a cut results file
    draw = tasks.get(results.get("task", "gait")).trials_figure
    if draw is not None:
        png = out.with_name(f"{out.stem}_trials.png")
        try:
            draw(results, png)
        except Exception as e:  # noqa: BLE001 (a figure never fails an evaluation: its numbers are written)
            print(f"[vian_jax] warning: the trials figure {png} failed ({type(e).__name__}: {e})", flush=True)
    return out


def _json_default(x):
    import numpy as np

    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(f"not JSON serializable: {type(x).__name__}")
