"""The scenes a run can train on: :data:`SCENES`, the one list of their names.

A run's ground is ``env.scene``, a name here (the Hydra group ``vian_jax/conf/scene/<name>.yaml``
sets it: ``scene=flat``, ``scene=steps``). Its :class:`Scene` record says how to build its two
models, the MJX training model and the full-collision model of the MuJoCo C-engine evaluation
(vian_jax.learn.sim2sim), and whether it has box steps for Table I's terrain row. The env config's
check (vian_jax.sim.envs.base.check_config), the randomization (RandomizationConfig.for_scene), the
envs and the C-engine evaluation read the record (:func:`get`) and test no names; a new scene is
one record below and its yaml (CONTRIBUTING.md, "Adding a scene"; tests/test_scenes.py).

The records build their models with the low-level loaders of :mod:`vian_jax.sim.robot.model`
(the MJCF files and :func:`~vian_jax.sim.robot.model.steps_spec`).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path

import mujoco

from vian_jax.sim.robot import constants as c
from vian_jax.sim.robot import model


@dataclasses.dataclass(frozen=True)
class Scene:
    """One ground a run can train on: its name and how to build its models."""

    name: str
    """The value of ``env.scene``, and the stem of its Hydra yaml, vian_jax/conf/scene/<name>.yaml."""
    training_model: Callable[[], mujoco.MjModel]
    """Builds the MJX training model (called with no arguments, a fresh ``MjModel`` each call): the A1
    with feet-only contacts and MJX's solver settings on this ground (the env sets its own physics step)."""
    c_engine_model: Callable[[], mujoco.MjModel]
    """Builds the model of the MuJoCo C-engine evaluation (no arguments, a fresh ``MjModel``): the same
    ground with the full-collision A1 (trunk, hips, thighs and calves collide too; MuJoCo's default
    solver iterations); vian_jax.learn.sim2sim sets its physics step."""
    terrain_steps: bool
    """Whether both models hold box steps ``step_0``, ``step_1``, ... (RandomizationConfig.terrain_steps
    randomizes their heights and widths; null there means on exactly in a scene where this is true)."""


def _steps_on(scene_xml: Path) -> mujoco.MjModel:
    """``scene_xml`` plus the default :data:`~vian_jax.sim.robot.constants.NUM_STEPS` box steps."""
    return model.steps_spec(scene_xml=scene_xml).compile()


#: The registered scenes by name (``env.scene``); a new one is one record here and its
#: vian_jax/conf/scene/<name>.yaml (tests/test_scenes.py checks that the two lists agree).
SCENES: dict[str, Scene] = {s.name: s for s in (
    Scene(
        name="flat",  # flat ground: scene.xml; the backflip's default
        training_model=functools.partial(model.compile_file, c.SCENE_XML),
        c_engine_model=functools.partial(model.compile_file, c.SCENE_FULL_XML),
        terrain_steps=False,
    ),
    Scene(
        name="steps",  # Table I's box steps across +x: scene_steps.xml; the gaits' default
        training_model=functools.partial(model.compile_file, c.SCENE_STEPS_XML),
        c_engine_model=functools.partial(_steps_on, c.SCENE_FULL_XML),
        terrain_steps=True,
    ),
)}


def get(name: str, field: str = "env.scene") -> Scene:
    """The record of scene ``name``; ValueError naming ``field`` (the config field that gave it) and
    the registered scenes if there is none."""
    if name not in SCENES:
        raise ValueError(f"{field}={name!r}: no such scene; expected one of {', '.join(SCENES)}")
    return SCENES[name]


def with_terrain_steps() -> tuple[str, ...]:
    """The names of the scenes with box steps (``terrain_steps``), in registry order."""
    return tuple(name for name, scene in SCENES.items() if scene.terrain_steps)
