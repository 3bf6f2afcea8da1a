"""Build step that puts the A1 model into the package; the metadata lives in pyproject.toml.

The MJCF files stay in the repository's ``assets/a1_mjcf/`` (their one checked-in copy). A built
wheel, and so ``pip install .``, carries them as ``vian_jax/assets/a1_mjcf/``, where
``vian_jax.ASSETS_DIR`` finds them; an editable install reads the repository's folder in place.
"""

from __future__ import annotations

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

#: The model folder in the repository, relative to this file.
MJCF_SOURCE = Path("assets") / "a1_mjcf"
#: Where the built package holds it, relative to the build folder.
MJCF_TARGET = Path("vian_jax") / "assets" / "a1_mjcf"


class BuildPyWithModel(build_py):
    """``build_py`` that also copies every file of ``assets/a1_mjcf/`` into the built package."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:  # the checkout's own folder is read in place
            return
        source = Path(__file__).resolve().parent / MJCF_SOURCE
        files = sorted(p for p in source.iterdir() if p.is_file()) if source.is_dir() else []
        if not files:
            raise FileNotFoundError(f"setup.py: {source} holds no model files; the wheel needs the A1 MJCF files")
        target = Path(self.build_lib) / MJCF_TARGET
        self.mkpath(str(target))
        for path in files:
            self.copy_file(str(path), str(target / path.name))


setup(cmdclass={"build_py": BuildPyWithModel})
