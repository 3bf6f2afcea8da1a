"""One configuration object for the CLI and the notebook alike.

`TrainConfig` is a typed dataclass; Hydra composes it from `vian_jax/conf/` (config groups `gait`,
`task`, `variant`, `preset`) and the command line's `key=value` overrides. The notebook calls
:func:`compose` with the same override strings and gets the same object.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

VARIANTS = ("vian", "rl", "rl_folded", "x11")
#: PPO's learning-rate schedules (PPOConfig.learning_rate_schedule).
LR_SCHEDULES = ("constant", "adaptive_kl")
#: How the env indexes the reference: one folded cycle by phase, or the clip's own cycles by time.
INDEXES = ("cycle", "time")
@dataclass
class PPOConfig:
    """Brax PPO hyperparameters (defaults: MuJoCo Playground's quadruped settings, paper's Adam lr)."""

    num_timesteps: int = 30_000_000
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
    """Adam learning rate (paper: 1e-3); with the adaptive_kl schedule, the rate it starts from."""
    learning_rate_schedule: str = "adaptive_kl"
    """constant: Adam at `learning_rate` throughout; adaptive_kl: after every minibatch the rate is divided by
    1.5 when the policy's KL divergence from the one that collected the batch is above 2 `desired_kl` and
    multiplied by 1.5 below `desired_kl` / 2, within [`min_learning_rate`, `max_learning_rate`] (rsl_rl's
    rule, as Brax's `ppo.train` applies it: `brax.training.agents.ppo.optimizer`)."""
    desired_kl: float = 0.02
    """KL divergence per minibatch that the adaptive_kl schedule steers to (rsl_rl's 0.01 held the rate near
    1e-4 and trained the horse more slowly: docs/training.md, "Learning rate")."""
    min_learning_rate: float = 1e-5
    """Lowest rate of the adaptive_kl schedule."""
    max_learning_rate: float = 1e-2
    """Highest rate of the adaptive_kl schedule."""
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
    num_epochs: int = 64
    """Training is split into about this many epochs (fewer when the training steps do not divide
    evenly: vian_jax.learn.ppo.layout); progress, logs and the policy selection after each."""
    checkpoint_every: int = 5
    """Save a checkpoint every this many epochs; the last epoch, and the epoch a Ctrl-C stops at, are
    always saved."""


@dataclass
class EvalConfig:
    """What every task's evaluation shares: its trials, their seed, randomization and policy mode.
    A task's protocol is a subclass with its own fields (its `Task.eval_class`: the gait's distance,
    time limit and corridor, `vian_jax.tasks.gait.record.GaitEvalConfig`); `eval.KEY=VALUE` sets
    either kind of field, and the run's task decides which exist (vian_jax.learn.runs.resolved_eval)."""

    num_trials: int = 20
    """Independent randomized trials."""
    randomize: bool = True
    """Domain randomization on during evaluation."""
    deterministic: bool = True
    """Use the policy's mean action."""
    seed: int = 1234
    """Seed of the evaluation trials (separate from training)."""
    time_limit: Optional[float] = None
    """A trial's length [s]; None: the task's own (the backflip's: its plan, the hold time and 1 s)."""
    target: float = 0.95
    """The success rate the run's policy should reach; the training's last line says whether it did
    (and, below it, the failures by cause), never claiming success below it."""
    precompile: Optional[bool] = None
    """Compile the evaluation's rollout in a thread while the training epochs run, so the evaluation
    after training starts at once (vian_jax.learn.train.LaterEvaluation); false: compiled when it
    starts. None: true where training runs on an accelerator (the epochs leave the host's cores
    free), false on the CPU (there the thread only takes the epochs' cores; docs/PERF.md)."""

    def check(self, where: str = "eval") -> None:
        """ValueError naming the field (``where.<field>``) of a value no evaluation runs with; a
        task's protocol adds its own fields' checks."""
        if not self.num_trials > 0:
            raise ValueError(f"{where}.num_trials={self.num_trials}: expected a number > 0")
        if not 0 < self.target <= 1:
            raise ValueError(f"{where}.target={self.target}: expected a success rate in (0, 1]")
        if self.time_limit is not None and not self.time_limit > 0:
            raise ValueError(f"{where}.time_limit={self.time_limit}: expected a time > 0 [s] (or null: the task's own)")


def typed_fields(cls: type, given: Any, where: str, owner: str = "") -> Any:
    """An instance of the dataclass ``cls`` from its defaults and the fields ``given`` (a mapping, as
    composed or read from config.yaml), each value converted to its field's type as Hydra does. A
    field ``cls`` lacks, or a value of the wrong type, is one ValueError naming ``where.<key>`` and
    what was expected (the fields of ``owner``, default ``cls``'s name, with the nearest name)."""
    import difflib

    from omegaconf.errors import ConfigKeyError, ValidationError

    given = OmegaConf.to_container(given) if OmegaConf.is_config(given) else dict(given or {})
    names = [f.name for f in dataclasses.fields(cls)]
    for key in given:
        if key not in names:
            near = difflib.get_close_matches(key, names, n=1)
            hint = f" (did you mean {where}.{near[0]}?)" if near else ""
            raise ValueError(f"{where}.{key}: no such field of {owner or cls.__name__}{hint}; expected one of {', '.join(names)}")
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(cls), given))
    except (ConfigKeyError, ValidationError) as err:
        key = getattr(err, "full_key", None) or getattr(err, "key", None)
        first = str(err).splitlines()[0]
        raise ValueError(f"{where}.{key}={given.get(key)!r}: {first}" if key in given else f"{where} ({owner or cls.__name__}): {first}") from None


@dataclass
class SelectConfig:
    """Which policy a run keeps: the one that scored best in a randomized evaluation during training."""

    every: int = 5
    """Evaluate every this many epochs, counted back from the last epoch (always evaluated); 0: no
    evaluation during training, the last epoch's policy is kept."""
    start: float = 0.5
    """Fraction of the training before the first evaluation."""
    num_trials: Optional[int] = None
    """Trials per evaluation; None: eval.num_trials (then the evaluation after training runs the same
    compiled program)."""
    seed: int = 4321
    """Seed of these trials, other than eval.seed: the run's eval.json is measured on trials that
    played no part in choosing the policy."""
    metric: str = "success_rate"
    """The measure of the task's evaluation summary that is maximized (ties go to the later epoch)."""


@dataclass
class CurriculumConfig:
    """A terrain curriculum (legged_gym's idea, on a schedule): the box steps of Table I grow from
    `start` of their sampled heights to their full heights over the first `until` of the training."""

    enabled: bool = False
    """Grow the terrain steps during training (needs the env's terrain_steps row: env.scene=steps);
    the evaluations, during and after training, always use the full heights."""
    start: float = 0.05
    """Fraction of each step's sampled height at the start of training, in (0, 1]."""
    until: float = 0.5
    """Fraction of the training by which the steps reach their full heights (linear growth), in (0, 1]."""


@dataclass
class ReferenceConfig:
    """How the run's gait reference is indexed (vian_jax.motion.reference.time_reference, docs/reference.md)."""

    index: Optional[str] = None
    """cycle: the clip's cycles folded into one mean cycle, sampled by phase; time: the clip's own
    cycles one after another, looped, sampled by clip time. None: the variant's own (rl: time;
    vian, x11, rl_folded: cycle); a task without cycles fixes cycle (vian_jax/tasks/backflip/defaults.yaml). Run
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
    """Task, a name of vian_jax.tasks.REGISTRY: gait (periodic clip) or backflip (aperiodic clip with key frames)."""
    clip: str = "horse_walk"
    """Built-in clip name (horse_walk, dog_trot, backflip) or path to a keypoint file: DeepLabCut CSV/H5
    (video analysis or labelled data), a flat CSV table (nose_x, nose_y, ... or SLEAP's CSV export), or
    SLEAP, LightningPose, Anipose, NWB files with source_software (docs/keypoints.md)."""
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
    frames: Optional[str] = None
    """Video frames of the clip to use, START:STOP (STOP not included), or all; None: the longest stretch in view."""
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
    itself (a `vian_jax.sim.envs.base.A1EnvConfig`: GaitConfig, BackflipConfig)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyperparameters."""
    eval: Any = field(default_factory=dict)
    """The evaluation protocol: composed, the fields given (`eval.KEY=VALUE`; config.yaml records them
    all); once the run is prepared (vian_jax.learn.runs.prepare), the task's protocol dataclass itself
    (its `Task.eval_class`: an `EvalConfig`, or the gait's `GaitEvalConfig`)."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """Terrain curriculum of the training env (off by default)."""
    select: SelectConfig = field(default_factory=SelectConfig)
    """Which epoch's policy is kept (policy/): the best of the evaluations during training."""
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
    """Short name of a clip for run folder names: the file's stem; for DeepLabCut's labelled data
    (`labeled-data/<video>/CollectedData_<scorer>.csv`), the video's name, its folder."""
    path = Path(str(clip))
    if path.stem.startswith("CollectedData_") and path.parent.name:
        return path.parent.name
    return path.stem


#: The suffix DeepLabCut adds to a video's name in its outputs: DLC_<network>_<project><date>shuffle<k>_<iterations>.
_DLC_SUFFIX = re.compile(r"DLC_[A-Za-z0-9]+_.*?shuffle\d+_\d+$")


def clip_label(clip: str, max_chars: int = 40) -> str:
    """A clip's name for figure titles and video labels: its `clip_stem` without DeepLabCut's scorer
    suffix, the middle elided ("...") beyond `max_chars` characters so that it fits whole."""
    stem = clip_stem(clip)
    stem = _DLC_SUFFIX.sub("", stem).rstrip("_-") or stem
    if len(stem) <= max_chars:
        return stem
    keep = max_chars - 3
    return stem[: (keep + 1) // 2] + "..." + stem[len(stem) - keep // 2:]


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
    from vian_jax import tasks

    store = ConfigStore.instance()
    store.store(name="vian_schema", node=TrainConfig)
    tasks.register_defaults(store)  # task=<name>: vian_jax/tasks/<name>/defaults.yaml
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
    if cfg.variant not in VARIANTS:
        raise ValueError(f"variant={cfg.variant!r}: expected one of {VARIANTS}")
    if cfg.reference.index not in (None, *INDEXES):
        raise ValueError(f"reference.index={cfg.reference.index!r}: expected one of {INDEXES} (or null: the variant's own)")
    if cfg.reference.contact not in ("speed", "height"):
        raise ValueError(f"reference.contact={cfg.reference.contact!r}: expected speed or height")
    if cfg.variant == "rl_folded" and cfg.reference.index == "time":
        raise ValueError("variant=rl_folded reference.index=time: the raw reference in time is variant=rl")
    _check_numbers(cfg)
    p = cfg.ppo
    if p.learning_rate_schedule not in LR_SCHEDULES:
        raise ValueError(f"ppo.learning_rate_schedule={p.learning_rate_schedule!r}: expected one of {LR_SCHEDULES}")
    if not p.min_learning_rate <= p.max_learning_rate:
        raise ValueError(f"ppo.min_learning_rate={p.min_learning_rate} > ppo.max_learning_rate={p.max_learning_rate}:"
                         " expected min <= max")
    for name in ("start", "until"):
        if not 0 < getattr(cfg.curriculum, name) <= 1:
            raise ValueError(f"curriculum.{name}={getattr(cfg.curriculum, name)}: expected a fraction in (0, 1]")
    if not 0 <= cfg.select.start <= 1:
        raise ValueError(f"select.start={cfg.select.start}: expected a fraction of the training in [0, 1]")
    if p.policy_distribution not in ("tanh_normal", "normal"):
        raise ValueError(f"ppo.policy_distribution={p.policy_distribution!r}: expected tanh_normal or normal")
    if check_paths:
        _check_paths(cfg)
    return cfg


#: Fields that must be > 0, and those that must be >= 0.
_POSITIVE = (
    "ppo.num_timesteps", "ppo.num_envs", "ppo.episode_length", "ppo.unroll_length", "ppo.batch_size",
    "ppo.num_minibatches", "ppo.num_updates_per_batch", "ppo.num_epochs", "ppo.learning_rate",
    "ppo.clipping_epsilon", "ppo.reward_scaling", "ppo.max_grad_norm", "ppo.init_noise_std", "ppo.desired_kl",
    "ppo.min_learning_rate", "ppo.max_learning_rate", "ppo.checkpoint_every",
    "video_seconds",
)
_NON_NEGATIVE = ("ppo.entropy_cost", "select.every")
#: The largest count JAX holds in its int32 step counters, scan lengths and array sizes.
INT32_MAX = 2**31 - 1
#: Counts that become int32 values in the compiled training (episode step counters, scan lengths, shapes).
_INT32 = ("ppo.num_envs", "ppo.episode_length", "ppo.unroll_length", "ppo.batch_size", "ppo.num_minibatches",
          "ppo.num_updates_per_batch", "ppo.num_epochs", "ppo.checkpoint_every")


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
    for name in _INT32:
        if _field(cfg, name) > INT32_MAX:
            raise ValueError(f"{name}={_field(cfg, name)}: expected at most {INT32_MAX} (counted in int32 when compiled)")
    if cfg.fps is not None and not cfg.fps > 0:
        raise ValueError(f"fps={cfg.fps}: expected a frame rate > 0 [Hz] (or leave it unset)")
    if not 0 <= cfg.likelihood_cutoff <= 1:
        raise ValueError(f"likelihood_cutoff={cfg.likelihood_cutoff}: expected a likelihood in [0, 1]"
                         " (DeepLabCut's likelihoods are probabilities)")
    if cfg.max_gap < 0:
        raise ValueError(f"max_gap={cfg.max_gap}: expected a number of frames >= 0")
    for name in ("period", "image_height"):
        if getattr(cfg, name) is not None and not getattr(cfg, name) > 0:
            raise ValueError(f"{name}={getattr(cfg, name)}: expected a number > 0 (or leave it unset)")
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
    per_step = rollouts * p.unroll_length  # the training steps of an epoch are one int32 scan (ppo.layout)
    per_epoch = math.ceil(math.ceil(p.num_timesteps / per_step) / p.num_epochs)
    if per_epoch > INT32_MAX:
        raise ValueError(
            f"ppo.num_timesteps={p.num_timesteps}: {per_epoch} training steps per epoch of {per_step} env steps"
            f" (ppo.num_epochs={p.num_epochs}) overflow int32; expected at most {INT32_MAX * p.num_epochs * per_step}"
            " (or more ppo.num_epochs)"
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
    """The run's reference indexing: `reference.index` (a task that plays its reference one way
    only sets it in its Hydra defaults, vian_jax/tasks/<task>/defaults.yaml, and its `Task.reference_index`
    refuses another: `vian_jax.tasks.for_run`), or where that is None the variant's own
    (time for rl, the paper's baseline on the unprocessed trajectories; cycle otherwise)."""
    if cfg.reference.index is not None:
        return cfg.reference.index
    return "time" if cfg.variant == "rl" else "cycle"


def to_object(node) -> TrainConfig:
    """An OmegaConf node (from Hydra) to a validated `TrainConfig`, its reference index resolved."""
    from vian_jax.motion.keypoints import parse_frames, parse_mapping

    obj = OmegaConf.to_object(node)
    if not isinstance(obj, TrainConfig):
        obj = TrainConfig(**obj)
    parse_frames(obj.frames, "frames=")
    obj = validate(dataclasses.replace(obj, mapping=parse_mapping(obj.mapping, "mapping=")))
    return dataclasses.replace(obj, reference=dataclasses.replace(obj.reference, index=reference_index(obj)))


def env_overrides(overrides: list[str] | tuple[str, ...]) -> list[str]:
    """`env.a.b=v` -> `++env.a.b=v`, `mapping.head=nose` -> `++mapping.head=nose`: `env` and `eval`
    (the task's environment and evaluation fields, checked where the run is prepared:
    vian_jax.learn.runs.prepare) and `mapping` (roles, checked by to_object) are free dicts, so their
    keys need not exist in the schema."""
    return [f"++{o}" if o.startswith(("env.", "eval.", "mapping.")) else o for o in overrides]


def compose_node(overrides: list[str] | tuple[str, ...] = ()):
    """The OmegaConf node Hydra composes from `overrides` (unvalidated); Hydra's own errors (an
    unknown group option or field, a value of the wrong type, an override that does not parse) and
    a `+key` that names no field are one-line ValueErrors naming the override and the valid choices."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    overrides = list(overrides)
    for override in overrides:
        check_added_key(override)
    register()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module="vian_jax.conf", version_base=None):
            return hydra_compose(config_name="config", overrides=env_overrides(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        raise ValueError(hydra_error_text(err, overrides)) from None
    finally:
        GlobalHydra.instance().clear()


def compose(overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """The notebook's entry: the same config the CLI builds from `overrides` (e.g. ["gait=dog"])."""
    return to_object(compose_node(overrides))


#: Fields whose values are free dicts (any key): the environment's and the evaluation's fields (the
#: task's dataclasses check them, vian_jax.learn.runs.prepare) and a clip's mapping.
FREE_DICTS = ("env", "eval", "mapping")


def schema_keys(cls: type | None = None, prefix: str = "") -> list[str]:
    """Every dotted field name of `TrainConfig` (nested dataclasses expanded; `env`, `eval` and `mapping` as one key each)."""
    import typing

    cls = cls or TrainConfig
    hints = typing.get_type_hints(cls)
    keys = []
    for f in dataclasses.fields(cls):
        keys.append(prefix + f.name)
        if dataclasses.is_dataclass(hints[f.name]):
            keys += schema_keys(hints[f.name], f"{prefix}{f.name}.")
    return keys


def _unknown_key_text(key: str, given: str) -> str:
    """`given`: <parent> has no field <name> (did you mean ...?); where --help lists them."""
    import difflib

    parent, _, name = key.rpartition(".")
    keys = schema_keys()
    siblings = [k for k in keys if k.rpartition(".")[0] == parent]
    near = difflib.get_close_matches(key, keys, n=1, cutoff=0.75)
    hint = f"; did you mean {near[0]}?" if near else ""
    if parent and parent not in keys:
        return f"{given}: no field {key!r}{hint} (python -m vian_jax.train --help lists every field)"
    where = f"{parent} has no field {name!r}" if parent else f"no field {key!r}"
    fields = ", ".join(k.rpartition(".")[2] for k in siblings)
    return (f"{given}: {where}{hint} ({parent or 'the run'} has {fields};"
            " python -m vian_jax.train --help lists every field)")


def check_added_key(override: str) -> None:
    """`+key=value` / `++key=value` adds `key` to the configuration in Hydra's syntax; here every key is
    a field of `TrainConfig`, so one that names no field (a typo: `+ppo.num_env=64`) is a ValueError,
    not a value silently ignored. Keys under `env.` and `mapping.` are free (see `env_overrides`)."""
    if not override.startswith("+"):
        return
    key = override.lstrip("+").split("=", 1)[0]
    if key.startswith("hydra.") or key.split(".")[0] in FREE_DICTS or key in schema_keys():
        return
    raise ValueError(_unknown_key_text(key, override) + "; '+' adds no new fields to a run's configuration")


def hydra_error_text(err: BaseException, overrides: list[str]) -> str:
    """One line for one of Hydra's (or OmegaConf's) composition errors: the override, what was wrong,
    and the valid choices (a config group's options, the fields beside an unknown one, the type)."""
    import re

    text = str(err)
    by_key = {o.lstrip("+~").split("=", 1)[0]: o for o in overrides}
    missing = re.search(r"Could not find '([^'/]+)/([^']+)'", text)
    if missing:
        group, option = missing.groups()
        options = re.search(r"Available options in '[^']+':\n((?:\t.*\n?)+)", text)
        choices = ", ".join(line.strip() for line in options[1].splitlines()) if options else "none"
        where = "vian_jax/tasks/__init__.py NAMES" if group == "task" else f"vian_jax/conf/{group}/"
        return f"{group}={option}: no such {group}; expected one of {choices} ({where})"
    cause = err.__cause__ if err.__cause__ is not None else err
    detail = str(cause)
    full_key = re.search(r"full_key: (\S+)", detail)
    key = full_key[1] if full_key else None
    given = by_key.get(key, key or "")
    first = detail.splitlines()[0] if detail else type(cause).__name__
    if key and re.search(r"Key '[^']+' not in", first):
        return _unknown_key_text(key, given)
    if key:
        kind = re.search(r"could not be converted to (\w+)|is not a valid (\w+)|is not a (\w+)", first)
        word = next((g for g in kind.groups() if g), "") if kind else ""
        value = given.split("=", 1)[-1]
        digits = " written in digits (20000000, not 2e7)" if any(ch in value.lower() for ch in "e.") else ""
        expected = {"Integer": f"a whole number{digits}", "Float": "a number", "bool": "true or false",
                    "ListConfig": "a list, e.g. [256, 128]"}.get(word)
        return f"{given}: expected {expected or first}{_default_text(key)}"
    token = re.search(r"input '([^']*)'", text)
    bad = next((o for o in overrides if token and token[1] and token[1] in o), None)
    if token:
        return f"{bad + ': ' if bad else ''}not a valid override ({text.splitlines()[0]}); expected KEY=VALUE in Hydra's syntax"
    at = re.search(r"at '([^']+)'", text)
    bad = by_key.get(at[1]) if at else None
    return f"{bad + ': ' if bad else ''}{' '.join(text.split())[:400]}"


def _default_text(key: str) -> str:
    """' (default: <value>)' of a field of `TrainConfig`, or '' where there is none."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        value = OmegaConf.select(OmegaConf.structured(TrainConfig), key, throw_on_missing=False)
    except OmegaConfBaseException:
        return ""
    if value is None or OmegaConf.is_config(value):
        return ""
    return f" ({key} is {str(value).lower() if isinstance(value, bool) else value} by default)"


def check_run_dir(run_dir: str | Path, key: str = "run_dir") -> None:
    """ValueError when the folder `run_dir` cannot be made (a file of that name, a parent that is a
    file or read-only, a place like /proc); makes nothing."""
    path = Path(run_dir).expanduser()
    if path.exists() and not path.is_dir():
        raise ValueError(f"{key}={run_dir}: a file, not a folder")
    if path.is_dir():
        return
    for attempt in range(5):  # runs started together (a sweep) make and remove the same parents
        made = []
        try:
            for parent in [*reversed(path.parents), path]:
                if not parent.exists():
                    try:
                        parent.mkdir()
                    except FileExistsError:  # another process made it just now
                        continue
                    made.append(parent)
            return
        except (FileExistsError, FileNotFoundError) as err:
            if attempt == 4:
                raise ValueError(f"{key}={run_dir}: cannot make this folder ({err.strerror}: {err.filename})") from None
        except OSError as err:
            raise ValueError(f"{key}={run_dir}: cannot make this folder ({err.strerror or type(err).__name__}: {err.filename})") from None
        finally:
            for folder in reversed(made):
                try:
                    folder.rmdir()
                except OSError:  # another process's folder is in it now: it stays
                    pass


def to_yaml(cfg: TrainConfig) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


def from_yaml(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """Loads a run folder's stored `config.yaml`, with `key=value` overrides on top; unknown keys are an error.

    The file must record every field that a run folder records since the environment's full
    configuration is written there (`reference`, and `env` with its physics step and scene); a file
    from an older version of vian_jax is refused (ValueError naming the file and the missing field):
    train the run again with this version. A file that is not YAML (cut short, edited badly) is a
    ValueError naming it and the line where reading stopped.
    """
    import yaml

    try:
        stored = OmegaConf.load(path)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"{path}: not a readable configuration{where} ({getattr(err, 'problem', None) or err};"
                         " the file is cut short or was edited); expected the YAML the run wrote") from None
    if not isinstance(stored, DictConfig):
        raise ValueError(f"{path}: not a configuration (a YAML {type(stored).__name__}); expected the mapping of fields"
                         " the run wrote")
    env = stored.get("env")
    missing = [name for name, present in (("reference", "reference" in stored),
                                          ("env.sim_dt", isinstance(env, DictConfig) and "sim_dt" in env),
                                          ("env.scene", isinstance(env, DictConfig) and "scene" in env)) if not present]
    if missing:
        raise ValueError(f"{path}: no field {missing[0]!r}: a run folder written by an older version of vian_jax"
                         " (it does not record the environment's full configuration); train it again with this version")
    from omegaconf.errors import OmegaConfBaseException

    try:
        stored_node = OmegaConf.merge(OmegaConf.structured(TrainConfig), stored)
    except OmegaConfBaseException as err:  # a value of the wrong type, e.g. a field cut to nothing
        key = getattr(err, "full_key", None)
        raise ValueError(f"{path}: {key or 'a field'}: {str(err).splitlines()[0]}; expected the values the run wrote"
                         " (the file is cut short or was edited)") from None
    node = OmegaConf.merge(stored_node, OmegaConf.from_dotlist(list(overrides)))
    return to_object(node)


def flat(node, prefix: str = "") -> dict:
    """A config node (OmegaConf, e.g. a loaded config.yaml) as {dotted key: value} (lists as lists)."""
    out = {}
    for k, v in node.items():
        if isinstance(v, DictConfig):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = OmegaConf.to_container(v) if OmegaConf.is_config(v) else v
    return out


def replace(cfg: TrainConfig, **changes) -> TrainConfig:
    return dataclasses.replace(cfg, **changes)
