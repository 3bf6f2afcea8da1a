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
from vian_jax.sim.deploy import DEPLOY_FILE, DEPLOY_VERSION, file_sha256
from vian_jax.learn.policy import check_finite, make_jax_policy, obs_size_of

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


#: The ONNX operator set the graph is written in (onnxruntime 1.19 and later run it).
ONNX_OPSET = 17
#: The largest |ONNX - JAX| action difference a written policy.onnx may have (float32 both).
ONNX_TOLERANCE = 1e-5


class ExportError(ValueError):
    """A policy that cannot be exported as asked (non-finite weights, a graph that does not match the
    JAX policy); the message names the file."""


def _normalizer_arrays(params: tuple, cfg: TrainConfig, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The observation normalizer's (mean, std) for the 'state' observation, float32 (identity where the
    run trained without normalization)."""
    normalizer = jax.device_get(params[0])
    mean, std = normalizer.mean, normalizer.std
    if isinstance(mean, dict):
        mean, std = mean["state"], std["state"]
    if not cfg.ppo.normalize_observations:
        return np.zeros(n, np.float32), np.ones(n, np.float32)
    return np.asarray(mean, np.float32), np.asarray(std, np.float32)


def policy_graph(params: tuple, env, cfg: TrainConfig):
    """The deterministic policy as an ONNX model, written directly from the parameters.

    What Brax's inference function computes (:func:`onnx_policy_fn`), node by node:
    ``(observation - mean) / std`` (the running statistics), each hidden layer ``Gemm`` then swish
    (``x * Sigmoid(x)``), the last layer's ``Gemm``, then the distribution's mode: ``Tanh`` of the
    first action-size outputs (tanh_normal: the rest are the scale) or the outputs themselves (normal:
    the mean), and ``Clip`` to [-1, 1] as the environment applies. Input ``observation`` (batch,
    state size) float32, output ``action`` (batch, action size). Needs only the ``onnx`` package: no
    tracing of JAX, so it works on every JAX version the package allows.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    sizes = obs_size_of(env)
    n = int(sizes["state"][0] if isinstance(sizes, dict) else sizes)
    action_size = int(env.action_size)
    mean, std = _normalizer_arrays(params, cfg, n)
    layers = _dense_layers(jax.device_get(params[1]))
    inits = [numpy_helper.from_array(mean, "obs_mean"), numpy_helper.from_array(std, "obs_std")]
    nodes = [helper.make_node("Sub", [ONNX_INPUT, "obs_mean"], ["centred"]),
             helper.make_node("Div", ["centred", "obs_std"], ["x0"])]
    x = "x0"
    for i, (w, b) in enumerate(layers):
        inits += [numpy_helper.from_array(np.asarray(w, np.float32), f"w{i}"),
                  numpy_helper.from_array(np.asarray(b, np.float32), f"b{i}")]
        nodes.append(helper.make_node("Gemm", [x, f"w{i}", f"b{i}"], [f"z{i}"]))
        x = f"z{i}"
        if i < len(layers) - 1:  # swish between layers (Brax's MLP default), none after the last
            nodes += [helper.make_node("Sigmoid", [x], [f"s{i}"]), helper.make_node("Mul", [x, f"s{i}"], [f"h{i}"])]
            x = f"h{i}"
    if cfg.ppo.policy_distribution == "tanh_normal":  # (loc, scale) side by side: the mode is tanh(loc)
        inits += [numpy_helper.from_array(np.array([0], np.int64), "loc_start"),
                  numpy_helper.from_array(np.array([action_size], np.int64), "loc_end"),
                  numpy_helper.from_array(np.array([1], np.int64), "loc_axis")]
        nodes += [helper.make_node("Slice", [x, "loc_start", "loc_end", "loc_axis"], ["loc"]),
                  helper.make_node("Tanh", ["loc"], ["mode"])]
        x = "mode"
    elif int(layers[-1][0].shape[1]) != action_size:
        raise ExportError(f"the policy's last layer has {layers[-1][0].shape[1]} outputs; a normal policy of"
                          f" this env has {action_size}")
    inits += [numpy_helper.from_array(np.array(-1.0, np.float32), "low"),
              numpy_helper.from_array(np.array(1.0, np.float32), "high")]
    nodes.append(helper.make_node("Clip", [x, "low", "high"], [ONNX_OUTPUT]))
    graph = helper.make_graph(
        nodes, "vian_jax_policy",
        [helper.make_tensor_value_info(ONNX_INPUT, TensorProto.FLOAT, ["batch", n])],
        [helper.make_tensor_value_info(ONNX_OUTPUT, TensorProto.FLOAT, ["batch", action_size])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)],
                              producer_name="vian_jax", doc_string=f"{cfg.task} {cfg.clip} {cfg.variant}")
    model.ir_version = min(model.ir_version, 8)  # what onnxruntime 1.19 reads
    onnx.checker.check_model(model)
    return model


def run_graph(model, obs: np.ndarray) -> np.ndarray:
    """`model`'s action for `obs` (batch, state size): onnxruntime where installed (what the robot runs),
    else onnx's reference evaluator."""
    obs = np.asarray(obs, np.float32)
    try:
        import onnxruntime
    except ImportError:
        from onnx.reference import ReferenceEvaluator

        return np.asarray(ReferenceEvaluator(model).run([ONNX_OUTPUT], {ONNX_INPUT: obs})[0])
    session = onnxruntime.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return np.asarray(session.run([ONNX_OUTPUT], {ONNX_INPUT: obs})[0])


def parity_observations(params: tuple, env, cfg: TrainConfig, count: int = 512, seed: int = 0) -> np.ndarray:
    """Observations to check the graph on: the normalizer's mean, and draws of mean + k std with k
    standard normal times 1, 3 and 10 (the range the running statistics say the robot senses, and far
    outside it, where tanh and Clip saturate)."""
    sizes = obs_size_of(env)
    n = int(sizes["state"][0] if isinstance(sizes, dict) else sizes)
    mean, std = _normalizer_arrays(params, cfg, n)
    rng = np.random.default_rng(seed)
    k = rng.standard_normal((count, n)) * np.repeat([1.0, 3.0, 10.0, 1.0], -(-count // 4))[:count, None]
    k[0] = 0.0
    return (mean + k * std).astype(np.float32)


def exact_policy_actions(params: tuple, env, cfg: TrainConfig, obs: np.ndarray) -> np.ndarray:
    """The JAX policy's actions for `obs` in full float32, what the ONNX graph computes: on the CPU where
    JAX has it, and at "highest" matmul precision (a GPU's default float32 matmul is TF32, whose
    actions differ from float32's by up to 7e-3 for a trained gait policy, measured on an H100)."""
    try:
        device = jax.devices("cpu")[0]
    except RuntimeError:  # JAX_PLATFORMS without cpu: the default device, at full precision
        device = None
    with jax.default_matmul_precision("highest"), jax.default_device(device):
        if device is not None:
            params = jax.device_put(params, device)
        return np.asarray(onnx_policy_fn(params, env, cfg)(jnp.asarray(obs)))


def check_finite_policy(params: tuple, where: str | Path) -> None:
    """ExportError naming `where` when any normalizer or policy parameter is not finite (`vian_jax.learn.policy.check_finite`)."""
    check_finite(params, where, ExportError)


def export_onnx_policy(run_dir: str | Path, params: tuple, env, cfg: TrainConfig,
                       observations: np.ndarray | None = None, where: str | Path | None = None) -> Path:
    """Writes RUN_DIR/policy.onnx (:func:`policy_graph`) once it matches the JAX policy
    (:func:`onnx_policy_fn`) within `ONNX_TOLERANCE` on `observations` (real ones, when the caller has
    them) and on :func:`parity_observations`; an `ExportError` naming `where` (the parameters' file)
    otherwise, and the old policy.onnx, if any, stays.

    The graph takes ``observation`` (batch, state size) float32 and returns ``action`` (batch,
    action size) in [-1, 1]; the observation normalizer is part of it.
    """
    import onnx

    where = where or "the policy's parameters"
    check_finite_policy(params, where)
    model = policy_graph(params, env, cfg)
    obs = parity_observations(params, env, cfg)
    if observations is not None:
        obs = np.concatenate([np.asarray(observations, np.float32).reshape(-1, obs.shape[-1]), obs])
    want = exact_policy_actions(params, env, cfg, obs)
    got = run_graph(model, obs)
    diff = float(np.max(np.abs(got - want))) if got.shape == want.shape else float("inf")
    if not diff <= ONNX_TOLERANCE:
        raise ExportError(f"{where}: the ONNX graph differs from the JAX policy by {diff:.3g} on {len(obs)}"
                          f" observations; expected at most {ONNX_TOLERANCE:g}; policy.onnx not written")
    path = Path(run_dir) / ONNX_FILE
    partial = path.with_name(f".{ONNX_FILE}.tmp")
    try:
        onnx.save(model, str(partial))
        partial.replace(path)  # never a cut policy.onnx, even when the disk fills
    finally:
        partial.unlink(missing_ok=True)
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


def export_deploy(run_dir: str | Path, params: tuple, env, cfg: TrainConfig,
                  observations: np.ndarray | None = None, where: str | Path | None = None) -> list[Path]:
    """Writes RUN_DIR/policy.onnx (checked against the JAX policy, :func:`export_onnx_policy`) and, for a
    task with a deployed controller (`Task.deploy_spec`), RUN_DIR/policy_deploy.json (the controller's
    file set, with policy.onnx's SHA-256 as ``onnx.sha256``); returns the paths written. Each file is
    written whole under a temporary name, then renamed, and recorded in the run's manifest
    (`vian_jax.learn.runs.record_files`)."""
    from vian_jax import tasks
    from vian_jax.learn import rundir, runs

    run_dir = Path(run_dir)
    paths = [export_onnx_policy(run_dir, params, env, cfg, observations=observations, where=where)]
    if tasks.get(cfg.task).deploy_spec is not None:
        spec = deploy_spec(env, cfg)
        spec["onnx"]["sha256"] = file_sha256(paths[0])  # the controller refuses a policy.onnx of other bytes
        paths.append(run_dir / DEPLOY_FILE)
        rundir.write_text_atomic(paths[-1], json.dumps(spec, indent=1))
    runs.record_files(run_dir, *(str(p.relative_to(run_dir)) for p in paths))
    return paths


#: The deployed controller's file set, as the run's manifest records it.
DEPLOY_FILES = (ONNX_FILE, DEPLOY_FILE)


def ensure_deploy_files(run_dir: str | Path) -> None:
    """Makes sure the run's controller file set is there and sound before the C engine or the player
    loads it: written from the checked policy (:func:`export_run`) where a file is missing, else
    checked against the run's manifest (`vian_jax.learn.runs.verify_files`; RunFileDamaged naming the
    file that differs; a folder that predates the manifest is used as it is)."""
    from vian_jax.learn import runs

    run_dir = Path(run_dir)
    if not all((run_dir / name).exists() for name in DEPLOY_FILES):
        print(f"[vian_jax] {run_dir}: writing the controller's file set ({', '.join(DEPLOY_FILES)})", flush=True)
        export_run(run_dir)
        return
    runs.verify_files(run_dir, *DEPLOY_FILES)


def export_run(run_dir: str | Path) -> list[Path]:
    """The deploy file set of a finished run folder, from its policy/ parameters; the run's files are
    checked first (`vian_jax.learn.runs`: its manifest, the policy's values and shapes), and nothing is
    written when one fails."""
    from vian_jax.learn import runs

    run_dir = Path(run_dir)
    cfg = runs.load_config(run_dir)
    env = runs.make_env(cfg, runs.load_reference(run_dir))
    where = run_dir / "policy" / "params.msgpack"
    return export_deploy(run_dir, runs.load_params(run_dir, env, cfg), env, cfg, where=where)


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
        import onnx  # noqa: F401  (before the run is loaded: the ONNX writer is the deploy extra)

        for path in export_run(args.run_dir):
            print(f"[vian_jax] wrote {path}")


if __name__ == "__main__":
    main()
