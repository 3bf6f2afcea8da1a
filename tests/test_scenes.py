"""The scene registry (vian_jax.sim.robot.scenes.SCENES): the one list of the grounds a run trains on,
in step with its Hydra group (vian_jax/conf/scene/), read by the env config's check, the randomization,
the MJX envs and the C-engine evaluation; a scene added there alone is what they all use.

No training and no MJX compilation: models are compiled in MuJoCo (and put on the device for the envs).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from vian_jax.sim.robot import scenes

SCENE_CONF_DIR = Path(__file__).resolve().parent.parent / "vian_jax" / "conf" / "scene"


def test_every_scene_has_its_hydra_yaml_and_no_other():
    conf = sorted(p.stem for p in SCENE_CONF_DIR.glob("*.yaml"))
    assert conf and sorted(scenes.SCENES) == conf, (
        f"registered {sorted(scenes.SCENES)}, Hydra defaults for {conf} (vian_jax/conf/scene/<scene>.yaml)")
    for name, scene in scenes.SCENES.items():
        assert scene.name == name
        assert yaml.safe_load((SCENE_CONF_DIR / f"{name}.yaml").read_text()) == {"env": {"scene": name}}, (
            f"vian_jax/conf/scene/{name}.yaml: expected to set env.scene: {name} (and nothing else)")


def test_each_task_trains_on_a_registered_scene():
    from vian_jax import tasks

    for name in tasks.NAMES:
        assert tasks.default_config(name).scene in scenes.SCENES, name


def test_each_scene_builds_both_models_with_the_steps_it_declares():
    """The training model: the A1 with feet-only contacts; the C-engine one: its body shapes collide too;
    both have box steps exactly where the record's terrain_steps says so."""
    from vian_jax.sim.robot import constants as c
    from vian_jax.sim.robot.model import step_geom_ids

    for name, scene in scenes.SCENES.items():
        train, full = scene.training_model(), scene.c_engine_model()
        for m in (train, full):
            assert (m.nq, m.nu) == (19, 12), name
            assert (step_geom_ids(m).size > 0) == scene.terrain_steps, f"scene {name}: terrain_steps={scene.terrain_steps}"
        assert step_geom_ids(train).size == step_geom_ids(full).size, name
        assert not _meets_floor(train, c.TRUNK_GEOM) and _meets_floor(full, c.TRUNK_GEOM), name
        assert all(_meets_floor(m, foot) for m in (train, full) for foot in c.FEET_GEOMS), name


def _meets_floor(m, geom: str) -> bool:
    """Whether the contact bits of geom ``geom`` and the floor let them collide."""
    import mujoco

    from vian_jax.sim.robot import constants as c

    g, f = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in (geom, c.FLOOR_GEOM))
    assert g >= 0 and f >= 0, geom
    return bool(m.geom_contype[g] & m.geom_conaffinity[f] or m.geom_contype[f] & m.geom_conaffinity[g])


def _one_line_value_error(call, match: str) -> str:
    with pytest.raises(ValueError, match=match) as err:
        call()
    assert "\n" not in str(err.value), str(err.value)
    return str(err.value)


def test_an_unknown_scene_is_one_clear_value_error():
    """`env.scene=hill` is refused where the run is prepared (before a run folder exists), by the env
    config's check, the randomization and the C-engine evaluation, naming the field and the scenes."""
    from vian_jax import config as config_lib
    from vian_jax.learn import runs, sim2sim
    from vian_jax.sim.envs.base import A1EnvConfig, check_config
    from vian_jax.sim.randomize import RandomizationConfig

    expected = r"env\.scene='hill': no such scene; expected one of flat, steps"
    _one_line_value_error(lambda: scenes.get("hill"), expected)
    _one_line_value_error(lambda: check_config(A1EnvConfig(scene="hill"), "env"), expected)
    _one_line_value_error(lambda: runs.resolved_env(config_lib.compose(["env.scene=hill"])), expected)
    _one_line_value_error(lambda: RandomizationConfig(terrain_steps=None).for_scene("hill"), "no such scene")
    _one_line_value_error(lambda: sim2sim.c_engine_model("hill"), expected)
    _one_line_value_error(lambda: check_config(A1EnvConfig(scene="hill"), "x.py GaitConfig"),
                          r"x\.py GaitConfig\.scene='hill': no such scene")


def test_a_registry_line_is_all_a_new_scene_needs(monkeypatch):
    """A scene registered alone (a copy of the steps under another name, and one of flat ground) is
    accepted by the run's config, decides the terrain-steps row, builds the envs and the C-engine model."""
    from vian_jax import config as config_lib
    from vian_jax import tasks
    from vian_jax.learn import runs, sim2sim
    from vian_jax.sim.envs.base import A1EnvConfig, check_config
    from vian_jax.sim.randomize import RandomizationConfig
    from vian_jax.sim.robot.model import step_geom_ids

    stairs = dataclasses.replace(scenes.SCENES["steps"], name="stairs")
    rough = dataclasses.replace(scenes.SCENES["flat"], name="rough")
    monkeypatch.setitem(scenes.SCENES, "stairs", stairs)
    monkeypatch.setitem(scenes.SCENES, "rough", rough)
    assert scenes.get("stairs") is stairs

    check_config(A1EnvConfig(scene="stairs", randomization=RandomizationConfig(terrain_steps=True)), "env")
    assert runs.resolved_env(config_lib.compose(["env.scene=stairs"])).scene == "stairs"
    auto = RandomizationConfig(terrain_steps=None)
    assert auto.for_scene("stairs").terrain_steps is True and auto.for_scene(stairs).terrain_steps is True
    assert auto.for_scene("rough").terrain_steps is False
    _one_line_value_error(
        lambda: check_config(A1EnvConfig(scene="rough", randomization=RandomizationConfig(terrain_steps=True)), "env"),
        r"env\.randomization\.terrain_steps: needs scene='steps' or scene='stairs' \(box steps to randomize\), got scene='rough'")

    model = sim2sim.c_engine_model("stairs", physics_dt=0.001)
    assert step_geom_ids(model).size > 0 and model.opt.timestep == 0.001
    assert step_geom_ids(sim2sim.c_engine_model("rough")).size == 0

    gait = tasks.make("gait", scene="stairs")
    assert gait.config.randomization.terrain_steps is True and gait.step_geom_ids.size > 0
    flip = tasks.make("backflip", scene="rough")
    assert flip.config.scene == "rough" and flip.step_geom_ids.size == 0


def test_the_records_build_the_models_the_loaders_did():
    """flat: scene.xml and scene_full.xml (load_model's "flat" and "full"); steps: scene_steps.xml and
    scene_full.xml plus the default box steps (what the C-engine evaluation compiled before the registry)."""
    import numpy as np

    from vian_jax.sim.robot import constants as c
    from vian_jax.sim.robot.model import load_model, steps_spec

    flat, steps = scenes.SCENES["flat"], scenes.SCENES["steps"]
    for built, expected in ((flat.training_model(), load_model("flat")), (flat.c_engine_model(), load_model("full")),
                            (steps.training_model(), load_model("steps")),
                            (steps.c_engine_model(), steps_spec(scene_xml=c.SCENE_FULL_XML).compile())):
        assert built.ngeom == expected.ngeom
        for field in ("geom_size", "geom_pos", "geom_contype", "geom_conaffinity", "body_mass"):
            assert np.array_equal(getattr(built, field), getattr(expected, field)), field
        assert (built.opt.iterations, built.opt.timestep) == (expected.opt.iterations, expected.opt.timestep)
