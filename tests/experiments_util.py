"""The scripts of experiments/ as tests use them: their path, or loaded as a module (they are not a package)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def experiment_path(name: str) -> Path:
    """experiments/<name>.py (FileNotFoundError naming it when absent)."""
    path = EXPERIMENTS / f"{name}.py"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such experiment script")
    return path


def load_experiment(name: str) -> ModuleType:
    """experiments/<name>.py executed as a fresh module named `name` (its `main` is not run)."""
    spec = importlib.util.spec_from_file_location(name, experiment_path(name))
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # as an import does: dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
