"""Saving, loading and exporting trained policies.

* `policy/params.msgpack` + `policy/network.json`: the Brax PPO parameters (normalizer, policy,
  value) for `vian_jax.learn.evaluate` and for continuing work in JAX (written and read by
  `vian_jax.learn.policy`).
* `policy_export.npz` + `policy_export.json`: a NumPy-only deterministic policy for the robot's
  computer (no JAX needed): observation normalization, the MLP weights, and the layout of the
  observation and action vectors. `NumpyPolicy(path)(obs)` returns the action in [-1, 1]; the
  action-to-foot-target mapping is described in the JSON (see docs/env.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vian_jax.config import TrainConfig
from vian_jax.sim.deploy import DEPLOY_FILE, DEPLOY_VERSION
from vian_jax.learn.policy import load_params, make_jax_policy, obs_size_of

EXPORT_VERSION = 1


def _dense_layers(policy_params) -> list[tuple[np.ndarray, np.ndarray]]:
    """The policy MLP's (kernel, bias) pairs in order, for Brax's tanh_normal (one MLP) and normal
    (an MLP of hidden layers, then a Dense mean head beside the learned std) policies."""
    layers = policy_params["params"]
    if "MLP_0" in layers:
        hidden = layers["MLP_0"]
        names = sorted(hidden, key=lambda n: int(n.split("_")[-1]))
        pairs = [(hidden[n]["kernel"], hidden[n]["bias"]) for n in names]
        pairs.append((layers["Dense_0"]["kernel"], layers["Dense_0"]["bias"]))
    else:
        names = sorted(layers, key=lambda n: int(n.split("_")[-1]))
        pairs = [(layers[n]["kernel"], layers[n]["bias"]) for n in names]
    return [(np.asarray(w), np.asarray(b)) for w, b in pairs]


def export_numpy_policy(run_dir: str | Path, params: tuple, env, cfg: TrainConfig) -> Path:
    """Writes policy_export.npz/.json into `run_dir` and returns the .npz path."""
    run_dir = Path(run_dir)
    normalizer, policy_params, _ = jax.device_get(params)
    mean, std = normalizer.mean, normalizer.std
    if isinstance(mean, dict):
        mean, std = mean["state"], std["state"]
    if not cfg.ppo.normalize_observations:
        mean, std = np.zeros_like(mean), np.ones_like(std)
    arrays = {"obs_mean": np.asarray(mean), "obs_std": np.asarray(std)}
    for i, (w, b) in enumerate(_dense_layers(policy_params)):
        arrays[f"w{i}"], arrays[f"b{i}"] = w, b
    path = run_dir / "policy_export.npz"
    np.savez(path, **arrays)
    meta = {
        "format_version": EXPORT_VERSION,
        "activation": "swish",
        "distribution": cfg.ppo.policy_distribution,
        "output": ("tanh(first action_size outputs of the last layer)" if cfg.ppo.policy_distribution == "tanh_normal"
                   else "the last layer's outputs (the mean), clipped to [-1, 1]"),
        "observation_key": "state",
        "observation_size": int(arrays["obs_mean"].shape[-1]),
        "action_size": int(env.action_size),
        "control_dt_s": float(env.dt),
        "task": cfg.task,
        "clip": cfg.clip,
        "variant": cfg.variant,
        "env_config": _jsonable(getattr(env, "config", {})),
    }
    (run_dir / "policy_export.json").write_text(json.dumps(meta, indent=2))
    return path


def _jsonable(obj):
    import dataclasses

    if dataclasses.is_dataclass(obj):
        obj = dataclasses.asdict(obj)
    return json.loads(json.dumps(obj, default=lambda o: np.asarray(o).tolist() if hasattr(o, "shape") else str(o)))


class NumpyPolicy:
    """The exported policy in NumPy: `NumpyPolicy(run_dir / "policy_export.npz")(obs) -> action`."""

    def __init__(self, path: str | Path):
        path = Path(path)
        meta_path = path.with_suffix(".json")
        self.meta = json.loads(meta_path.read_text())
        if self.meta.get("format_version") != EXPORT_VERSION:
            raise ValueError(f"{meta_path}: format_version {self.meta.get('format_version')!r}, expected {EXPORT_VERSION}")
        data = np.load(path)
        self.mean, self.std = data["obs_mean"], data["obs_std"]
        n = len([k for k in data.files if k.startswith("w")])
        self.layers = [(data[f"w{i}"], data[f"b{i}"]) for i in range(n)]
        self.action_size = int(self.meta["action_size"])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[-1] != self.mean.shape[-1]:
            raise ValueError(f"observation has {obs.shape[-1]} values, the policy expects {self.mean.shape[-1]}")
        x = (obs - self.mean) / self.std
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = x / (1.0 + np.exp(-x))  # swish
        if self.meta.get("distribution", "tanh_normal") == "tanh_normal":
            return np.tanh(x[..., : self.action_size])
        return np.clip(x[..., : self.action_size], -1.0, 1.0)


# --------------------------------------------------------------------------------------------
# ONNX policy and the deployed controller's file set (vian_jax.sim.deploy; docs/deploy.md).

ONNX_FILE = "policy.onnx"
#: onnxruntime's names of the graph's input and output.
ONNX_INPUT, ONNX_OUTPUT = "observation", "action"


def onnx_policy_fn(params: tuple, env, cfg: TrainConfig):
    """The deterministic JAX policy as a function of the robot's observation ('state') alone.

    It is Brax's own inference function (normalizer, MLP, distribution mode), with zeros for the
    critic's observation (the policy network never reads it) and the action clipped to [-1, 1]
    (what the environment applies).
    """
    policy = make_jax_policy(params, env, cfg, deterministic=True)
    sizes = obs_size_of(env)
    key = jax.random.PRNGKey(0)  # unused by the deterministic policy

    def fn(state: jax.Array) -> jax.Array:
        if isinstance(sizes, dict):
            obs = {k: state if k == "state" else jnp.zeros(state.shape[:-1] + tuple(s), state.dtype) for k, s in sizes.items()}
        else:
            obs = state
        return jnp.clip(policy(obs, key)[0], -1.0, 1.0)

    return fn


def export_onnx_policy(run_dir: str | Path, params: tuple, env, cfg: TrainConfig) -> Path:
    """Converts the policy (:func:`onnx_policy_fn`) with jax2onnx and writes RUN_DIR/policy.onnx.

    The graph takes ``observation`` (batch, state size) float32 and returns ``action`` (batch,
    action size) in [-1, 1]; the observation normalizer is part of it.
    """
    import logging

    import onnx
    from jax2onnx import to_onnx

    # jax2onnx imports all its plugins; those for other libraries (dm_pix) warn on this JAX version
    logging.getLogger("jax2onnx.plugins.plugin_system").setLevel(logging.ERROR)
    sizes = obs_size_of(env)
    n = sizes["state"][0] if isinstance(sizes, dict) else int(sizes)
    model = to_onnx(onnx_policy_fn(params, env, cfg), [("batch", n)], model_name="vian_jax_policy")
    graph = model.graph
    rename = {graph.input[0].name: ONNX_INPUT, graph.output[0].name: ONNX_OUTPUT}
    for node in graph.node:
        node.input[:] = [rename.get(x, x) for x in node.input]
        node.output[:] = [rename.get(x, x) for x in node.output]
    graph.input[0].name, graph.output[0].name = ONNX_INPUT, ONNX_OUTPUT
    onnx.checker.check_model(model)
    path = Path(run_dir) / ONNX_FILE
    onnx.save(model, str(path))
    return path


def deploy_spec(env, cfg: TrainConfig) -> dict:
    """What the run's deployed controller (`vian_jax.sim.deploy`) needs besides policy.onnx (JSON-ready).

    The fields every task's file holds (format, run, ONNX file, the controller's class, observation
    and action sizes, control period, history, joints, the leg geometry for the FK feet, the
    joint-target range and the PD gains of the model's position actuators: kp; kd = the joint
    damping; torque limit), then the task's own (its `Task.deploy_spec`: the observation layout and
    action mapping of its env, its reference or key-frame plan).
    """
    import mujoco

    from vian_jax import tasks
    from vian_jax.sim.robot import constants as c, kinematics

    task = tasks.get(cfg.task)
    if task.deploy_spec is None:
        raise ValueError(f"deploy_spec: task {cfg.task!r} has no deployed controller (its Task.deploy_spec is None)")
    m, ecfg = env.mj_model, env.config
    dofs = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    return {
        "format_version": DEPLOY_VERSION,
        "task": cfg.task, "clip": cfg.clip, "variant": cfg.variant,
        "controller": task.deploy_controller,
        "onnx": {"file": ONNX_FILE, "input": ONNX_INPUT, "output": ONNX_OUTPUT,
                 "normalization": "inside the graph (Brax running statistics)"},
        "observation_size": int(env.state_size),
        "action_size": int(env.action_size),
        "control_dt_s": float(ecfg.ctrl_dt),
        "history": int(ecfg.history),
        "joint_names": list(c.JOINT_NAMES),
        "nominal_joints": np.asarray(c.NOMINAL_JOINTS).tolist(),
        "legs": kinematics.GEOMETRY.to_json(),
        "joint_target_range": np.asarray(m.actuator_ctrlrange).tolist(),
        "kp": np.asarray(m.actuator_gainprm[:, 0]).tolist(),
        "kd": np.asarray(m.dof_damping[dofs]).tolist(),
        "torque_limit": np.asarray(m.actuator_forcerange[:, 1]).tolist(),
        "mujoco_version": mujoco.__version__,
        **task.deploy_spec(env, cfg),
    }


def export_deploy(run_dir: str | Path, params: tuple, env, cfg: TrainConfig) -> list[Path]:
    """Writes RUN_DIR/policy.onnx and, for a task with a deployed controller (`Task.deploy_spec`),
    RUN_DIR/policy_deploy.json (the controller's file set); returns the paths written."""
    from vian_jax import tasks

    run_dir = Path(run_dir)
    paths = [export_onnx_policy(run_dir, params, env, cfg)]
    if tasks.get(cfg.task).deploy_spec is not None:
        paths.append(run_dir / DEPLOY_FILE)
        paths[-1].write_text(json.dumps(deploy_spec(env, cfg), indent=1))
    return paths


def export_run(run_dir: str | Path) -> list[Path]:
    """The deploy file set of a finished run folder, from its policy/ parameters."""
    from vian_jax.learn import runs

    run_dir = Path(run_dir)
    cfg = runs.load_config(run_dir)
    env = runs.make_env(cfg, runs.load_reference(run_dir))
    return export_deploy(run_dir, load_params(run_dir / "policy", env, cfg), env, cfg)


def main(argv: list[str] | None = None) -> None:
    """`python -m vian_jax.export RUN_DIR`: writes policy.onnx and policy_deploy.json into the run folder."""
    import argparse

    from vian_jax._compat import ensure_brax_compat

    ensure_brax_compat()
    parser = argparse.ArgumentParser(prog="python -m vian_jax.export", description=main.__doc__.split(":")[1].strip())
    parser.add_argument("run_dir", help="a run folder written by python -m vian_jax.train")
    args = parser.parse_args(argv)
    if not (Path(args.run_dir) / "config.yaml").exists():
        parser.error(f"{args.run_dir}: no config.yaml (not a vian_jax run folder)")
    from vian_jax import cli

    with cli.cli_errors(ValueError, OSError, ImportError):  # a missing deploy extra: its install line
        import jax2onnx  # noqa: F401  (before the run is loaded: the ONNX exporter is the deploy extra)

        for path in export_run(args.run_dir):
            print(f"[vian_jax] wrote {path}")


if __name__ == "__main__":
    main()
