"""Domain randomization of the A1 (paper Table I; its ranges as read in docs/paper.md).

Two kinds of rows:

* **Model parameters** (mass, inertia, motor strength, motor friction, lateral friction, battery,
  joint friction, CoM offset, terrain steps) are written into the ``mjx.Model`` by
  :func:`domain_randomize`, in Brax's ``randomization_fn(model, rng) -> (model, in_axes)`` form
  (:func:`make_randomization_fn`). ``vian_jax.sim.envs.wrappers.RandomizedVmap`` calls it once, in the
  first reset, with one key per parallel environment: each environment keeps its
  parameters for the whole training run (the paper's Table I caption: "at the beginning of each
  training").
* **Per-episode values** (latency, external force) are not model parameters. The environment
  samples them with :func:`sample_episode_params` in ``reset`` and again inside ``step`` whenever
  an episode ends, so that they change from episode to episode even under Brax's
  ``AutoResetWrapper`` (which only restores a cached first state; docs/env.md).

Everything here is pure and vectorized; nothing is sampled at import.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Optional

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from vian_jax.sim.robot import constants as c, scenes

_FILE = "vian_jax/sim/randomize.py"


@dataclasses.dataclass
class RandomizationConfig:
    """Which rows of the paper's Table I are randomized, and their ranges (uniform sampling)."""

    enabled: bool = True
    """Master switch: False turns every row off (model rows and per-episode rows)."""
    mass: bool = True
    """Scale each robot body's mass (one factor per body)."""
    mass_range: tuple[float, float] = (0.8, 1.2)
    """Mass factor range [x default]."""
    inertia: bool = True
    """Scale each robot body's principal inertia (one factor per body, all three axes)."""
    inertia_range: tuple[float, float] = (0.5, 1.5)
    """Inertia factor range [x default]."""
    motor_strength: bool = True
    """Scale each motor's torque (kp, bias and torque limit; one factor per motor)."""
    motor_strength_range: tuple[float, float] = (0.8, 1.2)
    """Motor strength factor range [x default]."""
    motor_friction: bool = True
    """Add viscous friction (joint damping) to each actuated joint."""
    motor_friction_range: tuple[float, float] = (0.0, 0.05)
    """Added damping range [N m s/rad]."""
    latency: bool = True
    """Delay the applied joint targets (per episode, in physics substeps)."""
    latency_range: tuple[float, float] = (0.0, 0.04)
    """Latency range [s]; rounded to a whole number of physics steps (``sim_dt``, 5 ms by default)."""
    lateral_friction: bool = True
    """Set the sliding friction of every geom (floor, steps, feet) to one value per environment."""
    lateral_friction_range: tuple[float, float] = (0.5, 1.25)
    """Sliding friction coefficient range [-]."""
    battery: bool = True
    """Battery voltage: scales every motor's torque limit by V / battery_nominal."""
    battery_range: tuple[float, float] = (14.0, 16.8)
    """Battery voltage range [V]."""
    battery_nominal: float = 16.8
    """Voltage at which the torque limit is the nominal 33.5 N m (full charge) [V]."""
    joint_friction: bool = True
    """Add dry friction (frictionloss) to each actuated joint."""
    joint_friction_range: tuple[float, float] = (0.0, 0.05)
    """Added frictionloss range [N m]."""
    com_offset: bool = True
    """Shift the trunk's centre of mass (each axis independently)."""
    com_offset_range: tuple[float, float] = (-0.05, 0.05)
    """CoM shift range per axis [m]."""
    external_force: bool = True
    """Constant force on the trunk (per episode, each world axis independently)."""
    external_force_range: tuple[float, float] = (-3.0, 3.0)
    """External force range per axis [N]."""
    terrain_steps: Optional[bool] = False
    """Randomize the box steps (each step's height and width independently; true needs a scene with them,
    "steps"); null: on exactly when the scene has steps (the gait's default, so env.scene=flat alone turns it off)."""
    step_height_range: tuple[float, float] = (0.02, 0.06)
    """Step height range [m]."""
    step_width_range: tuple[float, float] = (0.18, 0.23)
    """Step width (along x) range [m]; the flat gap after each step is as long as the step."""
    pushes: bool = False
    """Push the trunk during the episode (gait env; off by default: not yet shown harmless to training):
    horizontal impulses of random size and direction, one every ``push_interval_range`` seconds
    (:func:`push_force`). The per-episode constant force (external_force) stays as it is."""
    push_impulse_range: tuple[float, float] = (0.0, 10.0)
    """Size of each push [N s] (the C-engine evaluation's push table goes up to 20 N s)."""
    push_duration: float = 0.1
    """How long each push acts [s], rounded to whole control steps (force = impulse / duration)."""
    push_interval_range: tuple[float, float] = (2.0, 5.0)
    """Time between push starts [s], drawn per episode; the first push starts a uniform fraction of one interval in."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if not f.name.endswith("_range"):
                continue
            value = getattr(self, f.name)
            if len(value) != 2 or not float(value[0]) <= float(value[1]):
                raise ValueError(
                    f"{_FILE} RandomizationConfig.{f.name}: expected (low, high) with low <= high, got {value!r}"
                )
        positive = ("mass_range", "inertia_range", "motor_strength_range", "battery_range",
                    "lateral_friction_range", "step_height_range", "step_width_range", "push_interval_range")
        for name in positive:
            if float(getattr(self, name)[0]) <= 0.0:
                raise ValueError(f"{_FILE} RandomizationConfig.{name}: expected positive values, got {getattr(self, name)!r}")
        if self.push_duration <= 0.0:
            raise ValueError(f"{_FILE} RandomizationConfig.push_duration: expected > 0 s, got {self.push_duration!r}")
        if self.push_duration >= float(self.push_interval_range[0]):
            raise ValueError(f"{_FILE} RandomizationConfig.push_duration: expected shorter than push_interval_range's low"
                             f" end {self.push_interval_range[0]!r} s (pushes must not overlap), got {self.push_duration!r}")
        for name in ("motor_friction_range", "joint_friction_range", "latency_range", "push_impulse_range"):
            if float(getattr(self, name)[0]) < 0.0:
                raise ValueError(f"{_FILE} RandomizationConfig.{name}: expected values >= 0, got {getattr(self, name)!r}")
        if not (self.terrain_steps is None or isinstance(self.terrain_steps, bool)):
            raise ValueError(f"{_FILE} RandomizationConfig.terrain_steps: expected true, false or null, got {self.terrain_steps!r}")
        if self.battery_nominal <= 0.0:
            raise ValueError(f"{_FILE} RandomizationConfig.battery_nominal: expected > 0 V, got {self.battery_nominal!r}")

    def on(self, row: str) -> bool:
        """True when ``row`` (a switch field name) is randomized (master switch included)."""
        return bool(self.enabled and getattr(self, row))

    def for_scene(self, scene: "str | scenes.Scene") -> "RandomizationConfig":
        """These rows in ``scene`` (a name in vian_jax.sim.robot.scenes.SCENES, or its record):
        terrain_steps null becomes the scene's own ``terrain_steps`` (true where it has box steps)."""
        record = scenes.get(scene) if isinstance(scene, str) else scene
        return self if self.terrain_steps is not None else dataclasses.replace(self, terrain_steps=record.terrain_steps)


# --------------------------------------------------------------------------------------------
# Names and ids read from the model itself (works for mujoco.MjModel and mjx.Model).


def _name2id(model: Any, kind: str, name: str) -> int:
    """Id of the object ``name`` of ``kind`` ("body", "geom", ...) in ``model``, or -1."""
    adr = np.asarray(getattr(model, f"name_{kind}adr"))
    names = model.names if isinstance(model.names, bytes) else bytes(model.names)
    for i, a in enumerate(adr):
        end = names.index(b"\0", int(a))
        if names[int(a):end].decode() == name:
            return i
    return -1


def robot_body_ids(model: Any) -> np.ndarray:
    """Ids of the bodies of the robot (the subtree rooted at the trunk)."""
    trunk = _name2id(model, "body", c.ROOT_BODY)
    if trunk < 0:
        raise ValueError(f"{_FILE}: model has no body named {c.ROOT_BODY!r}")
    return np.flatnonzero(np.asarray(model.body_rootid) == trunk).astype(np.int32)


def actuated_dof_ids(model: Any) -> np.ndarray:
    """Dof ids of the joints driven by the actuators, in actuator order."""
    joint_ids = np.asarray(model.actuator_trnid)[:, 0]
    return np.asarray(model.jnt_dofadr)[joint_ids].astype(np.int32)


def step_geom_ids(model: Any) -> np.ndarray:
    """Geom ids of ``step_0``, ``step_1``, ... in order (empty when the scene has none)."""
    ids = []
    while (gid := _name2id(model, "geom", f"step_{len(ids)}")) >= 0:
        ids.append(gid)
    return np.asarray(ids, dtype=np.int32)


# --------------------------------------------------------------------------------------------
# Model rows.

#: Model fields that :func:`domain_randomize` may write, per switch.
MODEL_FIELDS: dict[str, tuple[str, ...]] = {
    "mass": ("body_mass",),
    "inertia": ("body_inertia",),
    "motor_strength": ("actuator_gainprm", "actuator_biasprm", "actuator_forcerange"),
    "battery": ("actuator_forcerange",),
    "motor_friction": ("dof_damping",),
    "joint_friction": ("dof_frictionloss",),
    "lateral_friction": ("geom_friction",),
    "com_offset": ("body_ipos",),
    "terrain_steps": ("geom_pos", "geom_size", "geom_rbound", "geom_aabb"),
}


def _uniform(key: jax.Array, shape: tuple[int, ...], bounds: tuple[float, float]) -> jax.Array:
    return jax.random.uniform(key, shape, minval=float(bounds[0]), maxval=float(bounds[1]))


def domain_randomize(model: Any, rng: jax.Array, cfg: RandomizationConfig) -> tuple[Any, Any]:
    """Samples one set of model parameters per key in ``rng`` (shape (B, 2) or (B,) typed keys).

    Args:
        model: the nominal ``mjx.Model``.
        rng: a batch of PRNG keys, one per environment.
        cfg: which rows and ranges.

    Returns:
        ``(model, in_axes)``: the model with the randomized fields batched along a leading axis of
        size B, and a model-shaped tree with 0 for those fields and None elsewhere (for
        ``jax.vmap``). With every model row off, the model comes back unbatched and ``in_axes``
        is all None.
    """
    bodies = jnp.asarray(robot_body_ids(model))
    trunk = _name2id(model, "body", c.ROOT_BODY)
    dofs = jnp.asarray(actuated_dof_ids(model))
    steps = step_geom_ids(model)
    if cfg.on("terrain_steps") and steps.size == 0:
        raise ValueError(
            f"{_FILE} RandomizationConfig.terrain_steps: the model has no step geoms (step_0, ...); "
            f"use a scene with them ({', '.join(scenes.with_terrain_steps())}) or switch the row off"
        )
    steps = jnp.asarray(steps)
    nu = int(np.asarray(model.actuator_trnid).shape[0])

    def one(key: jax.Array) -> dict[str, jax.Array]:
        k = jax.random.split(key, 12)
        out: dict[str, jax.Array] = {}
        if cfg.on("mass"):
            # mass: x U[0.8, 1.2] per robot body
            scale = _uniform(k[0], (bodies.shape[0],), cfg.mass_range)
            out["body_mass"] = model.body_mass.at[bodies].multiply(scale)
        if cfg.on("inertia"):
            # inertia: x U[0.5, 1.5] per robot body (same factor on the 3 principal axes)
            scale = _uniform(k[1], (bodies.shape[0],), cfg.inertia_range)
            out["body_inertia"] = model.body_inertia.at[bodies].multiply(scale[:, None])
        strength = jnp.ones((nu,))
        if cfg.on("motor_strength"):
            # motor strength: x U[0.8, 1.2] per motor on kp (gain), the matching bias and the torque limit
            strength = _uniform(k[2], (nu,), cfg.motor_strength_range)
            out["actuator_gainprm"] = model.actuator_gainprm.at[:, 0].multiply(strength)
            out["actuator_biasprm"] = model.actuator_biasprm.at[:, 1:3].multiply(strength[:, None])
        torque_limit = strength
        if cfg.on("battery"):
            # battery: U[14.0, 16.8] V, torque limit x V / 16.8 (one voltage per environment)
            volts = _uniform(k[3], (), cfg.battery_range)
            torque_limit = strength * volts / cfg.battery_nominal
        if cfg.on("motor_strength") or cfg.on("battery"):
            out["actuator_forcerange"] = model.actuator_forcerange * torque_limit[:, None]
        if cfg.on("motor_friction"):
            # motor friction: joint damping + U[0, 0.05] N m s/rad per actuated joint
            extra = _uniform(k[4], (dofs.shape[0],), cfg.motor_friction_range)
            out["dof_damping"] = model.dof_damping.at[dofs].add(extra)
        if cfg.on("joint_friction"):
            # joint friction: frictionloss + U[0, 0.05] N m per actuated joint
            extra = _uniform(k[5], (dofs.shape[0],), cfg.joint_friction_range)
            out["dof_frictionloss"] = model.dof_frictionloss.at[dofs].add(extra)
        if cfg.on("lateral_friction"):
            # lateral friction: sliding friction of every geom = U[0.5, 1.25] (one per environment)
            mu = _uniform(k[6], (), cfg.lateral_friction_range)
            out["geom_friction"] = model.geom_friction.at[:, 0].set(mu)
        if cfg.on("com_offset"):
            # CoM position noise: trunk CoM + U[-0.05, 0.05] m per axis
            shift = _uniform(k[7], (3,), cfg.com_offset_range)
            out["body_ipos"] = model.body_ipos.at[trunk].add(shift)
        if cfg.on("terrain_steps"):
            # terrain steps: height U[0.02, 0.06] m, width U[0.18, 0.23] m per step, same start edge
            from vian_jax.sim.robot.model import step_geometry

            n = steps.shape[0]
            heights = _uniform(k[8], (n,), cfg.step_height_range)
            widths = _uniform(k[9], (n,), cfg.step_width_range)
            start_x = model.geom_pos[steps[0], 0] - model.geom_size[steps[0], 0]
            pos, size = step_geometry(heights, widths, start_x)
            out["geom_pos"] = model.geom_pos.at[steps].set(pos)
            out["geom_size"] = model.geom_size.at[steps].set(size)
            out["geom_rbound"] = model.geom_rbound.at[steps].set(jnp.linalg.norm(size, axis=-1))
            aabb = jnp.concatenate([jnp.zeros_like(size), size], axis=-1)
            out["geom_aabb"] = model.geom_aabb.at[steps].set(aabb)
        return out

    fields = jax.vmap(one)(rng)
    in_axes = jax.tree_util.tree_map(lambda _: None, model)
    if not fields:
        return model, in_axes
    in_axes = in_axes.tree_replace({name: 0 for name in fields})
    return model.tree_replace(fields), in_axes


def scale_step_heights(fields: dict[str, jax.Array], step_ids: Any, ratio: jax.Array | float) -> dict[str, jax.Array]:
    """Randomized model fields (``geom_pos``, ``geom_size`` and, where present, ``geom_rbound`` and
    ``geom_aabb``; any leading batch axes) with every box step's height multiplied by ``ratio``: the
    boxes keep standing on the floor (their centre and half-height in z scale together), their
    widths and places stay. The terrain curriculum's step (vian_jax.learn.ppo.train's ``curriculum``)."""
    steps = jnp.asarray(step_ids)
    size = fields["geom_size"].at[..., steps, 2].multiply(ratio)
    out = dict(fields, geom_size=size, geom_pos=fields["geom_pos"].at[..., steps, 2].multiply(ratio))
    if "geom_rbound" in fields:
        out["geom_rbound"] = fields["geom_rbound"].at[..., steps].set(jnp.linalg.norm(size[..., steps, :], axis=-1))
    if "geom_aabb" in fields:  # (centre offset, half sizes): the z half size
        out["geom_aabb"] = fields["geom_aabb"].at[..., steps, 5].set(size[..., steps, 2])
    return out


def make_randomization_fn(cfg: RandomizationConfig | Any) -> Callable[[Any, jax.Array], tuple[Any, Any]]:
    """``randomization_fn(model, rng) -> (model, in_axes)`` for ``brax.training.agents.ppo.train``.

    ``cfg`` is a :class:`RandomizationConfig`, or an environment exposing one as
    ``randomization_config`` (vian_jax.sim.envs tasks do), whose rows are then used.
    """
    if not isinstance(cfg, RandomizationConfig):
        inner = getattr(cfg, "randomization_config", None)
        if not isinstance(inner, RandomizationConfig):
            raise TypeError(
                f"{_FILE} make_randomization_fn: expected a RandomizationConfig or an env with "
                f".randomization_config, got {type(cfg).__name__}"
            )
        cfg = inner

    def randomization_fn(model: Any, rng: jax.Array) -> tuple[Any, Any]:
        return domain_randomize(model, rng, cfg)

    return randomization_fn


# --------------------------------------------------------------------------------------------
# Per-episode rows.


@flax.struct.dataclass
class EpisodeParams:
    """Per-episode randomized values that are not model parameters."""

    latency_substeps: jax.Array
    """() int32: delay of the applied joint targets, in physics steps."""
    force: jax.Array
    """(3,) constant external force on the trunk, world frame [N]."""
    push_interval: jax.Array = dataclasses.field(default_factory=lambda: jnp.zeros(()))
    """() time between push starts [s] (0: no pushes; row ``pushes``)."""
    push_offset: jax.Array = dataclasses.field(default_factory=lambda: jnp.zeros(()))
    """() start of the first push [s]."""
    push_key: jax.Array = dataclasses.field(default_factory=lambda: jnp.zeros((2,), jnp.uint32))
    """(2,) uint32 key the pushes' sizes and directions are drawn from (push k from fold_in(key, k))."""


def sample_episode_params(rng: jax.Array, cfg: RandomizationConfig, sim_dt: float) -> EpisodeParams:
    """Latency (rounded to whole physics steps of ``sim_dt``), external force and push schedule for one episode.

    The push schedule's key is folded out of ``rng`` apart from the latency and force draws, so
    switching ``pushes`` on leaves those as they were.
    """
    if cfg.on("pushes"):
        k_push, k_when, k_first = jax.random.split(jax.random.fold_in(rng, 0x505553), 3)
        interval = _uniform(k_when, (), cfg.push_interval_range)
        push = {"push_interval": interval, "push_offset": jax.random.uniform(k_first, ()) * interval,
                "push_key": jax.random.key_data(k_push) if jnp.issubdtype(k_push.dtype, jax.dtypes.prng_key) else k_push}
    else:
        push = {}
    k_lat, k_force = jax.random.split(rng)
    if cfg.on("latency"):
        latency = _uniform(k_lat, (), cfg.latency_range)
        substeps = jnp.round(latency / sim_dt).astype(jnp.int32)
    else:
        substeps = jnp.zeros((), jnp.int32)
    if cfg.on("external_force"):
        force = _uniform(k_force, (3,), cfg.external_force_range)
    else:
        force = jnp.zeros((3,))
    return EpisodeParams(latency_substeps=substeps, force=force, **push)


def push_force(episode: EpisodeParams, step: jax.Array, cfg: RandomizationConfig, ctrl_dt: float) -> jax.Array:
    """(3,) horizontal push force on the trunk [N] during control step ``step`` of the episode (0-based).

    In whole control steps, with P = round(interval / ctrl_dt) and s0 = round(offset / ctrl_dt), push
    k = (step - s0) // P starts at step s0 + k P and lasts n = max(1, round(push_duration / ctrl_dt))
    steps with force J / (n * ctrl_dt) along (cos a, sin a, 0), J ~ U(push_impulse_range) and
    a ~ U(0, 2 pi) drawn from fold_in(push_key, k): its impulse is exactly J. Zero when the row is off.
    """
    if not cfg.on("pushes"):
        return jnp.zeros((3,))
    n = max(1, int(round(cfg.push_duration / ctrl_dt)))
    period = jnp.maximum(jnp.round(episode.push_interval / ctrl_dt).astype(jnp.int32), n + 1)
    since = jnp.asarray(step, jnp.int32) - jnp.round(episode.push_offset / ctrl_dt).astype(jnp.int32)
    k = jnp.floor_divide(since, period)
    active = (since >= 0) & (since - k * period < n)
    u = jax.random.uniform(jax.random.fold_in(jnp.asarray(episode.push_key, jnp.uint32), k), (2,))
    lo, hi = float(cfg.push_impulse_range[0]), float(cfg.push_impulse_range[1])
    size = (lo + u[0] * (hi - lo)) / (n * ctrl_dt)
    angle = 2.0 * jnp.pi * u[1]
    return jnp.where(active, size, 0.0) * jnp.stack([jnp.cos(angle), jnp.sin(angle), jnp.zeros(())])


def max_latency_substeps(cfg: RandomizationConfig, sim_dt: float) -> int:
    """Largest delay :func:`sample_episode_params` can return, in physics steps."""
    if not cfg.on("latency"):
        return 0
    return int(np.round(float(cfg.latency_range[1]) / sim_dt))


# --------------------------------------------------------------------------------------------
# What the critic sees.

#: Names of the entries of :func:`privileged_params`, in order.
PRIVILEGED_NAMES: tuple[str, ...] = (
    ("mass", "inertia")
    + tuple(f"strength_{name}" for name in c.ACTUATOR_NAMES)
    + ("motor_friction", "lateral_friction", "battery", "joint_friction",
       "com_x", "com_y", "com_z", "latency", "force_x", "force_y", "force_z")
)


def _normalize(x: jax.Array, bounds: tuple[float, float]) -> jax.Array:
    lo, hi = float(bounds[0]), float(bounds[1])
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return (x - mid) / (half if half > 0 else 1.0)


def privileged_params(model: Any, nominal: Any, episode: EpisodeParams, cfg: RandomizationConfig, sim_dt: float) -> jax.Array:
    """The randomized parameters of one environment, each mapped to [-1, 1] over its range.

    Read back from the (possibly randomized) ``model`` against the ``nominal`` one, so they are
    right whatever produced the model. Order: :data:`PRIVILEGED_NAMES`. Mass is the whole robot's
    ratio (total mass), inertia the trunk's (summed principal moments); motor and joint friction
    the mean added value over the joints; lateral friction the floor's (the floor has contact
    priority, so its friction is the contacts').
    """
    bodies = robot_body_ids(nominal)
    trunk = _name2id(nominal, "body", c.ROOT_BODY)
    dofs = actuated_dof_ids(nominal)
    mass = jnp.sum(model.body_mass[bodies]) / jnp.sum(nominal.body_mass[bodies])
    inertia = jnp.sum(model.body_inertia[trunk]) / jnp.sum(nominal.body_inertia[trunk])
    strength = model.actuator_gainprm[:, 0] / nominal.actuator_gainprm[:, 0]
    damping = jnp.mean(model.dof_damping[dofs] - nominal.dof_damping[dofs])
    frictionloss = jnp.mean(model.dof_frictionloss[dofs] - nominal.dof_frictionloss[dofs])
    floor = _name2id(nominal, "geom", c.FLOOR_GEOM)
    mu = model.geom_friction[floor, 0]
    limit = model.actuator_forcerange[0, 1] / (nominal.actuator_forcerange[0, 1] * strength[0])
    volts = limit * cfg.battery_nominal
    com = model.body_ipos[trunk] - nominal.body_ipos[trunk]
    latency = episode.latency_substeps.astype(jnp.float32) * sim_dt
    parts = [
        _normalize(mass, cfg.mass_range)[None],
        _normalize(inertia, cfg.inertia_range)[None],
        _normalize(strength, cfg.motor_strength_range),
        _normalize(damping, cfg.motor_friction_range)[None],
        _normalize(mu, cfg.lateral_friction_range)[None],
        _normalize(volts, cfg.battery_range)[None],
        _normalize(frictionloss, cfg.joint_friction_range)[None],
        _normalize(com, cfg.com_offset_range),
        _normalize(latency, cfg.latency_range)[None],
        _normalize(episode.force, cfg.external_force_range),
    ]
    return jnp.concatenate(parts).astype(jnp.float32)
