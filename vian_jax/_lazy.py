"""Lazy package attributes: a stage folder names what it offers without importing it.

``vian_jax.motion``, ``vian_jax.sim`` and ``vian_jax.learn`` list their modules and main names in
their ``__init__``; the module behind a name is imported when the name is first read, so that
importing one part (the JAX-free controller ``vian_jax.sim.deploy``, the run-folder module
``vian_jax.learn.runs``) does not load JAX through its folder.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_attributes(package: str, modules: tuple[str, ...], names: dict[str, str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package``: its ``modules`` (submodule names) and ``names``
    (attribute -> the submodule that defines it), each imported when first read."""

    def __getattr__(name: str) -> Any:
        if name in modules:
            return importlib.import_module(f"{package}.{name}")
        if name in names:
            return getattr(importlib.import_module(f"{package}.{names[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*modules, *names})

    return __getattr__, __dir__
