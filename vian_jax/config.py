"""One configuration object for the CLI and the notebook alike.

`TrainConfig` is a typed dataclass; Hydra composes it from `vian_jax/conf/` (config groups `gait`,
`task`, `variant`, `preset`) and the command line's `key=value` overrides. The notebook calls
:func:`compose` with the same override strings and gets the same object.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

VARIANTS = ("vian", "rl", "rl_folded", "x11")
#: How the env indexes the reference: one folded cycle by phase, or the clip's own cycles by time.
INDEXES = ("cycle", "time")
#: Folder of the tasks' Hydra defaults, one <task>.yaml per task registered in vian_jax.learn.tasks.REGISTRY.
TASK_CONF_DIR = Path(__file__).resolve().parent / "conf" / "task"


def task_names() -> tuple[str, ...]:
    """The tasks a run may name: those with Hydra defaults in conf/task/ (tests/test_structure.py
    checks that these are the registered ones; the registry itself is not imported here, since the
    task modules import this one)."""
    return tuple(sorted(p.stem for p in TASK_CONF_DIR.glob("*.yaml")))


def task_reference_index(task: str) -> str | None:
    """The reference index a task fixes in its Hydra defaults (``reference.index`` in
    conf/task/<task>.yaml: cycle for a task whose reference has no cycles to play in time, the
    backflip's key frames), or None where the task leaves it to the variant (a gait)."""
    import yaml

    path = TASK_CONF_DIR / f"{task}.yaml"
    defaults = yaml.safe_load(path.read_text()) if path.exists() else None
    reference = (defaults or {}).get("reference") or {}
    return reference.get("index")


@dataclass
class PPOConfig:
    """Brax PPO hyperparameters (defaults: MuJoCo Playground's quadruped settings, paper's Adam lr)."""

    num_timesteps: int = 60_000_000
    """Environment steps to train for."""
    num_envs: int = 8192
    """Parallel environments (over all devices)."""
    episode_length: int = 1000
    """Steps per training episode (20 s at 50 Hz)."""
    unroll_length: int = 20
    """Steps per rollout before an update."""
    batch_size: int = 256
    """Rollouts per minibatch."""
    num_minibatches: int = 32
    """Minibatches per update epoch."""
    num_updates_per_batch: int = 4
    """SGD passes over each batch."""
    discounting: float = 0.97
    """Discount factor gamma."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    learning_rate: float = 1e-3
    """Adam learning rate (paper: 1e-3)."""
    entropy_cost: float = 1e-2
    """Entropy bonus weight."""
    clipping_epsilon: float = 0.2
    """PPO ratio clip."""
    reward_scaling: float = 1.0
    """Multiplier on rewards inside the loss."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    normalize_observations: bool = True
    """Running mean/std normalization of observations."""
    policy_hidden: list[int] = field(default_factory=lambda: [512, 256, 128])
    """Policy MLP hidden sizes."""
    value_hidden: list[int] = field(default_factory=lambda: [512, 256, 128])
    """Value MLP hidden sizes."""
    policy_distribution: str = "tanh_normal"
    """Brax action distribution: tanh_normal (squashed, state-dependent std) or normal (learned std)."""
    init_noise_std: float = 1.0
    """Initial action noise std of the normal distribution (ignored by tanh_normal)."""
    num_epochs: int = 10
    """Training is split into this many epochs; progress, logs and checkpoints after each."""


@dataclass
class EvalConfig:
    """The paper's task: move steadily forward 10 m; 20 trials with domain randomization."""

    num_trials: int = 20
    """Independent randomized trials."""
    distance: float = 10.0
    """Forward distance to reach for success [m]."""
    time_limit: float = 40.0
    """Trial time limit [s]."""
    corridor: float = 1.0
    """Allowed lateral deviation from the start line [m]."""
    randomize: bool = True
    """Domain randomization on during evaluation."""
    deterministic: bool = True
    """Use the policy's mean action."""
    seed: int = 1234
    """Seed of the evaluation trials (separate from training)."""
    precompile: Optional[bool] = None
    """Compile the evaluation's rollout in a thread while the training epochs run, so the evaluation
    after training starts at once (vian_jax.learn.train.LaterEvaluation); false: compiled when it
    starts. None: true where training runs on an accelerator (the epochs leave the host's cores
    free), false on the CPU (there the thread only takes the epochs' cores; docs/PERF.md)."""


@dataclass
class ReferenceConfig:
    """How the run's gait reference is indexed (vian_jax.motion.reference.time_reference, docs/reference.md)."""

    index: Optional[str] = None
    """cycle: the clip's cycles folded into one mean cycle, sampled by phase; time: the clip's own
    cycles one after another, looped, sampled by clip time. None: the variant's own (rl: time;
    vian, x11, rl_folded: cycle); a task without cycles fixes cycle (conf/task/backflip.yaml). Run
    folders from before this field existed load as cycle."""
    contact: str = "speed"
    """Gait contact rule (vian_jax.motion.reference.build_reference): speed, a foot moving over the ground at under
    0.3 of the body's speed, decided frame by frame before the fold; height, the paper's gamma rule on the
    folded cycle. Run folders from before this field existed load as speed."""


@dataclass
class DistributedConfig:
    """Several hosts through JAX's own runtime (`jax.distributed.initialize`); off by default."""

    coordinator: Optional[str] = None
    """host:port of process 0's coordinator; None: a single process (every local GPU is still used)."""
    num_processes: int = 1
    """Number of processes (hosts) in the job."""
    process_id: int = 0
    """This process's index, 0 .. num_processes - 1."""
    cpu_collectives: str = "gloo"
    """Collectives implementation when the processes run on CPUs (tests): gloo or mpi."""


@dataclass
class TrainConfig:
    """A whole run: what to imitate, how to train, how to evaluate."""

    task: str = "gait"
    """Task: gait (periodic clip) or backflip (aperiodic clip with key frames)."""
    clip: str = "horse_walk"
    """Built-in clip name (horse_walk, dog_trot, backflip) or path to a DeepLabCut CSV/H5."""
    mapping: Any = None
    """Body-part mapping of a user's clip: a built-in name, a dict role -> body part
    (`mapping.head=nose mapping.FR=RF_hoof_tip ...`) or a YAML/JSON file of them (read into the
    dict, so config.yaml records the mapping itself); None auto-detects (vian_jax.motion.keypoints.mapping)."""
    fps: Optional[float] = None
    """Frame rate of a user's clip, when the file has no sidecar [Hz]."""
    individual: Optional[str] = None
    """The animal to read from a multi-animal file (required when it has several)."""
    period: Optional[float] = None
    """Gait period of the clip [s]; None measures it (vian_jax.motion.period)."""
    likelihood_cutoff: float = 0.6
    """Keypoints below this likelihood are missing (DeepLabCut's pcutoff default)."""
    max_gap: int = 6
    """Longest run of missing frames filled by interpolation [frames]."""
    image_height: Optional[float] = None
    """Image height used to flip y [px]; None: the clip's sidecar, else its largest confident y."""
    skip_bad_rows: bool = False
    """Leave out CSV rows whose cell count differs from the header (their frames become gaps)."""
    source_software: Optional[str] = None
    """Pose tool of the clip for the movement reader (SLEAP, LightningPose, ...); None: by suffix."""
    variant: str = "vian"
    """Ablation: vian (X-11 reference + RL), rl (raw reference in time + RL, the paper's baseline),
    rl_folded (raw reference folded into one cycle + RL), x11 (X-11 open loop, no RL)."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """Indexing of the gait reference (cycle or time)."""
    seed: int = 0
    """Training seed."""
    randomize: bool = True
    """Domain randomization (paper Table I) during training."""
    env: Any = field(default_factory=dict)
    """The task's environment config: composed, the fields given (`env.KEY=VALUE`; config.yaml records
    them all); once the run is prepared (vian_jax.learn.runs.prepare), the task's config dataclass
    itself (vian_jax.sim.envs: GaitConfig, BackflipConfig)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """Evaluation protocol."""
    distributed: DistributedConfig = field(default_factory=DistributedConfig)
    """Multi-host launch (see docs/training.md)."""
    run_dir: Optional[str] = None
    """Output folder; None: runs/<task>_<clip>_<variant>_<timestamp>."""
    resume: Optional[str] = None
    """A run folder to continue from its last checkpoint."""
    video: bool = True
    """Render a rollout video at the end (skipped with a message where no OpenGL exists)."""
    video_seconds: float = 8.0
    """Length of the rollout video [s]."""
    compilation_cache: Optional[str] = "~/.cache/vian_jax/jax"
    """JAX's persistent compilation cache folder: a second run of the same command loads its compiled
    programs instead of compiling them; null compiles without it (JAX_COMPILATION_CACHE_DIR still applies)."""


def clip_stem(clip: str) -> str:
    """Short name of a clip for run folder names."""
    return Path(str(clip)).stem


def default_run_dir(cfg: TrainConfig) -> str:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return str(Path("runs") / f"{cfg.task}_{clip_stem(cfg.clip)}_{cfg.variant}_{stamp}")


def _run_dir_resolver(resume, run_dir, task, clip, variant) -> str:
    if resume not in (None, "None", "null"):
        return str(resume)
    if run_dir not in (None, "None", "null"):
        return str(run_dir)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return str(Path("runs") / f"{task}_{clip_stem(clip)}_{variant}_{stamp}")


def register() -> None:
    """Registers the schema with Hydra's ConfigStore and the run-folder resolver (idempotent)."""
    ConfigStore.instance().store(name="vian_schema", node=TrainConfig)
    if not OmegaConf.has_resolver("vian_run_dir"):
        OmegaConf.register_new_resolver("vian_run_dir", _run_dir_resolver, use_cache=True)


def validate(cfg: TrainConfig, check_paths: bool = False) -> TrainConfig:
    """Checks values Hydra's types cannot (counts, ranges, divisibility); returns cfg.

    `check_paths` also checks the files a start needs: the clip (a new run) or the run folder and
    its config.yaml (`resume=`; then only those: the run's fields are its config.yaml's, checked
    when it is loaded). Each error is a ValueError naming the field and what was expected.
    """
    if check_paths and cfg.resume:
        _check_paths(cfg)
        return cfg
    if cfg.task not in task_names():
        raise ValueError(f"task={cfg.task!r}: expected one of {task_names()}")
    if cfg.variant not in VARIANTS:
        raise ValueError(f"variant={cfg.variant!r}: expected one of {VARIANTS}")
    if cfg.reference.index not in (None, *INDEXES):
        raise ValueError(f"reference.index={cfg.reference.index!r}: expected one of {INDEXES} (or null: the variant's own)")
    if cfg.reference.contact not in ("speed", "height"):
        raise ValueError(f"reference.contact={cfg.reference.contact!r}: expected speed or height")
    if cfg.variant == "rl_folded" and cfg.reference.index == "time":
        raise ValueError("variant=rl_folded reference.index=time: the raw reference in time is variant=rl")
    fixed = task_reference_index(cfg.task)
    if fixed is not None and cfg.reference.index not in (None, fixed):
        raise ValueError(f"reference.index={cfg.reference.index}: task={cfg.task} plays its reference by {fixed} only"
                         f" ({TASK_CONF_DIR.name}/{cfg.task}.yaml; only a gait has cycles to play in time)")
    _check_numbers(cfg)
    p = cfg.ppo
    if p.policy_distribution not in ("tanh_normal", "normal"):
        raise ValueError(f"ppo.policy_distribution={p.policy_distribution!r}: expected tanh_normal or normal")
    if check_paths:
        _check_paths(cfg)
    return cfg


#: Fields that must be > 0, and those that must be >= 0.
_POSITIVE = (
    "ppo.num_timesteps", "ppo.num_envs", "ppo.episode_length", "ppo.unroll_length", "ppo.batch_size",
    "ppo.num_minibatches", "ppo.num_updates_per_batch", "ppo.num_epochs", "ppo.learning_rate",
    "ppo.clipping_epsilon", "ppo.reward_scaling", "ppo.max_grad_norm", "ppo.init_noise_std",
    "eval.num_trials", "eval.distance", "eval.time_limit", "eval.corridor", "video_seconds",
)
_NON_NEGATIVE = ("ppo.entropy_cost",)


def _field(cfg: TrainConfig, name: str):
    value = cfg
    for part in name.split("."):
        value = getattr(value, part)
    return value


def _check_numbers(cfg: TrainConfig) -> None:
    """Positive counts, ranges and PPO's batch divisibility (see `vian_jax.learn.ppo.layout`)."""
    for name in _POSITIVE:
        if not _field(cfg, name) > 0:
            raise ValueError(f"{name}={_field(cfg, name)}: expected a number > 0")
    for name in _NON_NEGATIVE:
        if not _field(cfg, name) >= 0:
            raise ValueError(f"{name}={_field(cfg, name)}: expected a number >= 0")
    if cfg.fps is not None and not cfg.fps > 0:
        raise ValueError(f"fps={cfg.fps}: expected a frame rate > 0 [Hz] (or leave it unset)")
    p = cfg.ppo
    if not 0 < p.discounting <= 1:
        raise ValueError(f"ppo.discounting={p.discounting}: expected gamma in (0, 1]")
    if not 0 <= p.gae_lambda <= 1:
        raise ValueError(f"ppo.gae_lambda={p.gae_lambda}: expected lambda in [0, 1]")
    for name in ("policy_hidden", "value_hidden"):
        sizes = list(getattr(p, name))
        if not sizes or any(n < 1 for n in sizes):
            raise ValueError(f"ppo.{name}={sizes}: expected one or more layer sizes >= 1")
    rollouts = p.batch_size * p.num_minibatches
    if rollouts % p.num_envs:
        near = sorted((d for d in range(1, rollouts + 1) if rollouts % d == 0), key=lambda d: abs(d - p.num_envs))[:3]
        raise ValueError(
            f"ppo.batch_size*ppo.num_minibatches={p.batch_size}*{p.num_minibatches}={rollouts} must be a multiple of"
            f" ppo.num_envs={p.num_envs}: e.g. ppo.num_envs={' or '.join(map(str, sorted(near)))}, or ppo.batch_size"
            f" a multiple of {p.num_envs // math.gcd(p.num_envs, p.num_minibatches)}"
        )
    minimum = p.num_epochs * rollouts * p.unroll_length
    if p.num_timesteps < minimum:
        raise ValueError(
            f"ppo.num_timesteps={p.num_timesteps} is less than one training step per epoch: ppo.num_epochs={p.num_epochs}"
            f" x {rollouts * p.unroll_length} env steps (ppo.batch_size*ppo.num_minibatches*ppo.unroll_length);"
            f" expected >= {minimum}, or fewer ppo.num_epochs"
        )


def _check_paths(cfg: TrainConfig) -> None:
    """The clip of a new run, or the folder and config.yaml of `resume=`."""
    if cfg.resume:
        folder = Path(cfg.resume)
        if not folder.is_dir():
            raise ValueError(f"resume={cfg.resume!r}: no such folder")
        if not (folder / "config.yaml").is_file():
            raise ValueError(f"resume={cfg.resume!r}: {folder / 'config.yaml'} not found (not a vian_jax run folder)")
        return
    from vian_jax.examples import clip_path

    try:
        clip_path(cfg.clip)
    except FileNotFoundError as err:
        raise ValueError(str(err)) from None


def uses_x11(cfg: TrainConfig) -> bool:
    """Whether the run's reference pattern is X-11's seasonal (vian, x11) or the raw series (rl, rl_folded)."""
    return cfg.variant not in ("rl", "rl_folded")


def reference_index(cfg: TrainConfig) -> str:
    """The run's reference indexing: `reference.index`, or where that is None the one its task fixes
    (:func:`task_reference_index`: cycle for backflips), else the variant's own (time for rl, the
    paper's baseline on the unprocessed trajectories; cycle otherwise)."""
    if cfg.reference.index is not None:
        return cfg.reference.index
    return task_reference_index(cfg.task) or ("time" if cfg.variant == "rl" else "cycle")


def to_object(node) -> TrainConfig:
    """An OmegaConf node (from Hydra) to a validated `TrainConfig`, its reference index resolved."""
    from vian_jax.motion.keypoints import parse_mapping

    obj = OmegaConf.to_object(node)
    if not isinstance(obj, TrainConfig):
        obj = TrainConfig(**obj)
    obj = validate(dataclasses.replace(obj, mapping=parse_mapping(obj.mapping, "mapping=")))
    return dataclasses.replace(obj, reference=dataclasses.replace(obj.reference, index=reference_index(obj)))


def env_overrides(overrides: list[str] | tuple[str, ...]) -> list[str]:
    """`env.a.b=v` -> `++env.a.b=v`, `mapping.head=nose` -> `++mapping.head=nose`: `env` (environment-
    config overrides, checked by vian_jax.sim.envs.make) and `mapping` (roles, checked by to_object) are
    free dicts, so their keys need not exist in the schema."""
    return [f"++{o}" if o.startswith(("env.", "mapping.")) else o for o in overrides]


def compose(overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """The notebook's entry: the same config the CLI builds from `overrides` (e.g. ["gait=dog"])."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register()
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="vian_jax.conf", version_base=None):
        node = hydra_compose(config_name="config", overrides=env_overrides(list(overrides)))
    return to_object(node)


def to_yaml(cfg: TrainConfig) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


def from_yaml(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """Loads a run folder's stored `config.yaml`, with `key=value` overrides on top; unknown keys are an error.

    The file must record every field that a run folder records since the environment's full
    configuration is written there (`reference`, and `env` with its physics step and scene); a file
    from an older version of vian_jax is refused (ValueError naming the file and the missing field):
    train the run again with this version.
    """
    stored = OmegaConf.load(path)
    env = stored.get("env")
    missing = [name for name, present in (("reference", "reference" in stored),
                                          ("env.sim_dt", isinstance(env, DictConfig) and "sim_dt" in env),
                                          ("env.scene", isinstance(env, DictConfig) and "scene" in env)) if not present]
    if missing:
        raise ValueError(f"{path}: no field {missing[0]!r}: a run folder written by an older version of vian_jax"
                         " (it does not record the environment's full configuration); train it again with this version")
    node = OmegaConf.merge(OmegaConf.structured(TrainConfig), stored, OmegaConf.from_dotlist(list(overrides)))
    return to_object(node)


def replace(cfg: TrainConfig, **changes) -> TrainConfig:
    return dataclasses.replace(cfg, **changes)
