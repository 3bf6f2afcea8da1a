"""One smoke-trained gait run folder (and one backflip) for the training, deploy and C-engine tests,
trained once per test session.

Under pytest-xdist every worker asks for it; the first trains it (``python -m vian_jax.train
gait=horse preset=smoke``, its video included, a minute or two on 2 CPU cores) under a file lock in
the session's shared base temporary folder, the others wait and reuse it. The command's output is
kept beside the folder (`smoke_run_output`). Tests that change a run copy it first.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path


#: The gait run's command-line arguments (with ``preset=smoke``): it compiles its evaluation during
#: training as on a GPU (eval.precompile's default is off on the CPU).
GAIT_ARGS = ["gait=horse", "eval.precompile=true"]


def smoke_run_dir(tmp_path_factory, task: str = "gait") -> Path:
    """The run folder (config.yaml, reference.npz, policy/, policy.onnx, policy_deploy.json, ...);
    ``task="backflip"``: a smoke-trained backflip run (``task=backflip preset=smoke``) instead."""
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    name = "deploy_smoke_run" if task == "gait" else f"deploy_smoke_run_{task}"
    run_dir = shared / name
    task_args = GAIT_ARGS if task == "gait" else [f"task={task}", "video=false"]
    with open(shared / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (run_dir / "policy_deploy.json").exists():
            env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
            proc = subprocess.run([sys.executable, "-m", "vian_jax.train", *task_args, "preset=smoke", f"run_dir={run_dir}"],
                                  capture_output=True, text=True, timeout=1200, env=env)
            assert proc.returncode == 0, f"smoke training failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
            (shared / f"{name}.stdout").write_text(proc.stdout)
            (shared / f"{name}.stderr").write_text(proc.stderr)
    return run_dir


def smoke_run_output(tmp_path_factory, task: str = "gait", stream: str = "stdout") -> str:
    """What ``python -m vian_jax.train`` printed while training `smoke_run_dir(task)` (``stream="stderr"``:
    to its standard error)."""
    run_dir = smoke_run_dir(tmp_path_factory, task)
    return (run_dir.parent / f"{run_dir.name}.{stream}").read_text()
