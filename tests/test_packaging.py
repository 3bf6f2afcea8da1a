"""The package as a user installs it: a wheel built from the repository's files (``pip wheel .``),
installed into a fresh virtual environment, makes and steps an env from a folder outside the
repository, and its console script answers.

The virtual environment sees the dependencies installed for the Python that runs the tests (the
site-packages folders it imports from, whether that Python is a virtual environment of its own or
the system's: `--system-site-packages` would reach only the base installation's) and gets the wheel
alone (``--no-deps``), so nothing but the build backend is downloaded. The build runs on a
copy of the repository's files (tracked and untracked, without git-ignored ones, as a fresh clone
with the working tree's changes), so that it writes no build folder into the checkout.
"""

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]

PROBE = """
import json
import jax
import jax.numpy as jnp
import vian_jax
from vian_jax import config, examples
from vian_jax.learn import runs

cfg = config.compose(["gait=horse", "preset=smoke"])
reference = runs.build_reference(cfg)
env = runs.make_env(cfg, reference, randomize=False)
state = jax.jit(env.reset)(jax.random.PRNGKey(0))
step = jax.jit(env.step)
for _ in range(3):
    state = step(state, jnp.zeros(env.action_size))
print(json.dumps({
    "package": vian_jax.__file__,
    "model": str(vian_jax.ASSETS_DIR),
    "clip": str(examples.example_path("horse_walk")),
    "time": float(state.pipeline_state.time),
    "finite": bool(jnp.all(jnp.isfinite(state.obs["state"]))),
}))
"""


def _run(cmd: list, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # nothing may reach the checkout
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env={**env, "JAX_PLATFORMS": "cpu"},
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def _repository_files() -> list[str]:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs a git checkout of the repository (the build copies its files)")
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout
    return [name for name in out.split("\0") if name and (REPO / name).is_file()]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """``pip wheel .`` of a copy of the repository's files."""
    src = tmp_path_factory.mktemp("source")
    for name in _repository_files():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, src / name)
    dist = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", dist, src], cwd=dist)
    (found,) = dist.glob("vian_jax-*.whl")
    return found


def test_wheel_holds_the_model_examples_and_conf(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"vian_jax/assets/a1_mjcf/{p.name}" for p in (REPO / "assets" / "a1_mjcf").iterdir() if p.is_file()}
    for folder in ("vian_jax/examples/data", "vian_jax/conf"):
        expected |= {p.relative_to(REPO).as_posix() for p in (REPO / folder).rglob("*")
                     if p.suffix in (".csv", ".json", ".yaml")}
    assert len(expected) > 20
    assert not expected - names, f"missing from {wheel.name}: {sorted(expected - names)}"


def _dependency_sites() -> list[str]:
    """The site-packages folders this interpreter imports from (a virtual environment's, the system's,
    the user's, any a .pth file adds), the checkout's excepted."""
    sites = []
    for entry in dict.fromkeys(sys.path):
        path = Path(entry or ".").resolve()
        if path.name in ("site-packages", "dist-packages") and path.is_dir() and not path.is_relative_to(REPO):
            sites.append(str(path))
    return sites


def _venv_with_the_test_dependencies(venv: Path, cwd: Path) -> Path:
    """A fresh virtual environment whose Python imports, after its own packages, those of the Python running
    the tests (a .pth file adding each of `_dependency_sites` as a site folder, its own .pth files read as in
    any site folder); returns its python."""
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=cwd)
    python = venv / "bin" / "python"
    own = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=cwd).stdout.strip()
    lines = [f"import site; site.addsitedir({site!r})" for site in _dependency_sites()]
    assert lines, sys.path
    (Path(own) / "_vian_jax_test_dependencies.pth").write_text("\n".join(lines) + "\n")
    return python


def test_installed_wheel_makes_and_steps_an_env(wheel, tmp_path):
    """Before: the venv was made with `--system-site-packages` from `sys.executable`; run from a virtual
    environment, that reaches the base Python's packages, not the environment's (No module named 'jax')."""
    venv = tmp_path / "venv"
    python = _venv_with_the_test_dependencies(venv, tmp_path)
    # The test's site holds pip (and, on a developer's machine, an editable vian_jax, which
    # --ignore-installed leaves alone: the venv's own copy comes first on sys.path).
    _run([python, "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--ignore-installed", wheel], cwd=tmp_path)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "probe.py").write_text(textwrap.dedent(PROBE))
    result = json.loads(_run([python, "probe.py"], cwd=outside).stdout.strip().splitlines()[-1])
    site = venv.resolve()
    for key in ("package", "model", "clip"):
        assert Path(result[key]).resolve().is_relative_to(site), f"{key} comes from {result[key]}, not the venv"
    assert result["model"].endswith("vian_jax/assets/a1_mjcf")
    assert result["finite"] and result["time"] == pytest.approx(3 * 0.02)

    page = _run([venv / "bin" / "vian-train", "--help"], cwd=outside).stdout
    assert "ppo.num_timesteps=" in page and "preset: default, smoke" in page
    # Hydra finds the installed package's conf/ (config_path pkg://vian_jax.conf), not a checkout's
    job = _run([python, "-m", "vian_jax.train", "gait=dog", "preset=smoke", "--cfg", "job"], cwd=outside).stdout
    assert "clip: dog_trot" in job and "num_timesteps: 2048" in job
