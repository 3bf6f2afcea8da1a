"""What a new user meets first: `--help`, the lines printed around ours, the ETA, the smoke note."""

import dataclasses
import os
import subprocess
import sys
import textwrap

import pytest

from vian_jax import cli, config as config_lib
from vian_jax import tasks
from vian_jax.learn.ppo import EpochReport
from vian_jax.learn.train import RunLogger

NOISE = ("No OpenGL_accelerate module loaded", "Failed to import warp", "Using JAX default device")


def _python(code: str, tmp_path) -> str:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc.stdout + proc.stderr


def test_help_shows_every_field_with_its_docstring(tmp_path):
    out = _python("from vian_jax.learn import train; train.main(['gait=dog', '--help'])", tmp_path)
    assert "Powered by Hydra" not in out and "env: {}" not in out
    assert "clip=dog_trot" in out, "values are not the composed ones"
    assert "ppo.num_timesteps=30000000\n      Environment steps to train for." in out
    assert "env.sim_dt=" in out and "Physics step [s]" in out
    assert "env.randomization.mass_range=[0.8, 1.2]\n      Mass factor range [x default]." in out
    assert "variant: " in out and "preset: default, smoke" in out
    assert not any(noise in out for noise in NOISE), out[:2000]


def test_help_of_the_backflip_task_lists_its_env():
    page = cli.train_help(["task=backflip"])
    assert "Environment fields of task=backflip (vian_jax.tasks.backflip.env.BackflipConfig)" in page
    assert "task=gait --help lists the gait environment's and evaluation's fields." in page


@pytest.mark.parametrize("cls", [config_lib.TrainConfig, config_lib.PPOConfig, config_lib.EvalConfig,
                                 *(type(tasks.default_config(name)) for name in tasks.NAMES),
                                 *{tasks.get(name).eval_class for name in tasks.NAMES} - {None}])
def test_every_field_carries_a_docstring(cls):
    """The help page is only as good as the docstrings: a new field without one fails here."""
    instance = cls()
    rows = cli.field_rows(cls, dataclasses.asdict(instance))
    assert len(rows) > 3
    undocumented = [key for key, _, doc in rows if not doc]
    assert not undocumented, f"{cls.__name__}: fields without a docstring: {undocumented}"


def test_field_docs_reads_the_string_under_each_field():
    gait_eval = tasks.get("gait").eval_class
    docs = cli.field_docs(gait_eval)
    assert docs["distance"] == "Forward distance to reach for success [m]."
    assert docs["time_limit"] == "A trial's length [s]."  # the gait's own, under its redefinition
    assert docs["seed"] == "Seed of the evaluation trials (separate from training)."  # the shared base's
    assert set(docs) == {f.name for f in dataclasses.fields(gait_eval)}


_NOISY = """
import logging, sys, warnings
logging.basicConfig(level=logging.INFO, stream=sys.stdout)  # as Hydra's job logging sets it up
{quiet}
import OpenGL.acceleratesupport  # logs that no accelerator is installed
import mujoco
from mujoco import mjx  # prints that the optional Warp backend is missing
mjx.put_model(mujoco.MjModel.from_xml_string("<mujoco/>"))  # logs the default device
logging.getLogger("vian_jax.test").info("our own info line")
logging.getLogger("OpenGL.acceleratesupport").warning("a library warning")
warnings.warn("our own warning")
print("our own print")
"""


def test_quiet_third_party_drops_the_start_up_lines_and_keeps_ours(tmp_path):
    loud = _python(_NOISY.format(quiet=""), tmp_path)
    assert all(noise in loud for noise in NOISE), "the libraries no longer print these; update NOISE"
    quiet = _python(_NOISY.format(quiet="from vian_jax import cli; cli.quiet_third_party()"), tmp_path)
    assert not [noise for noise in NOISE if noise in quiet], quiet
    for ours in ("our own info line", "a library warning", "our own warning", "our own print"):
        assert ours in quiet


def test_eta_under_a_second_does_not_read_zero(tmp_path, capsys):
    logger = RunLogger(tmp_path, total_steps=2048)
    try:
        logger.epoch(EpochReport(epoch=1, env_steps=1024, total_env_steps=2048, seconds=0.4,
                                 steps_per_second=2560.0, eta_seconds=0.4, metrics={}))
    finally:
        logger.close()
    line = capsys.readouterr().out
    assert "(50.0%)" in line
    assert "ETA 0s" not in line and "training ETA <1s" in line


def test_smoke_note_says_what_the_preset_cannot_show():
    note = cli.smoke_note(config_lib.compose(["gait=horse", "preset=smoke"]))
    assert "4 trials" in note and "a trial of 2 s cannot cover the task's 10 m" in note
    assert "success 0.00 is expected" in note and "20 randomized trials" in note


def test_help_of_a_multirun_composes_the_first_of_each_sweep():
    """`python -m vian_jax.train -m gait=dog,horse seed=0,1,2 --help` shows the first job's values
    (it used to end in a Hydra lexer traceback on `-m`)."""
    assert cli.first_of_each_sweep(["gait=dog,horse", "seed=0,1,2", "ppo.num_envs=64", "seed=range(3)"]) == [
        "gait=dog", "seed=0", "ppo.num_envs=64", "seed=0"]
    with pytest.raises(ValueError, match=r"seed=\[1: not a valid override"):
        cli.first_of_each_sweep(["seed=[1"])
    page = cli.train_help(cli.first_of_each_sweep(["gait=dog,horse", "seed=3,4"]))
    assert "clip=dog_trot" in page and "\n  seed=3\n" in page
