"""The test session's shared settings: one JAX compilation cache, and the slow files first.

**One JAX persistent compilation cache for the whole session**, shared by the xdist workers.

Many test files build the same environment at the same batch size and jit the same step; with one
cache the second file loads the compiled program instead of compiling it again (on 2 CPU cores a
gait env step compiles in about 17 s and loads in about 4 s). The cache starts empty in every
session, in a temporary folder that the session removes at its end, so a run never depends on what
an earlier one left behind. Set JAX_COMPILATION_CACHE_DIR yourself to keep a cache between sessions.
The command-line runs that tests start use the run's own `compilation_cache` setting, as users' do.

**The slow files first.** pytest-xdist (``--dist loadfile``) hands whole files to the two workers in
collection order, so a minutes-long file collected last (test_wrappers.py sorts near the end) runs
alone while the other worker idles. `SLOW_FIRST` sends the files of minutes first and leaves the
many quick ones to fill in at the end. test_train.py leads: it trains the session's shared smoke run
folders (tests/smoke_run.py) that test_deploy.py and test_sim2sim.py reuse later without waiting.
pytest-xdist 3.8 and later re-sort loadfile's files by their number of tests unless
``--no-loadscope-reorder`` is given (pyproject's addopts): files of few but long tests (test_wrappers.py,
test_rollout.py, test_notebook.py) then came last, each alone on a worker.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

_OWNED = "VIAN_TEST_JIT_CACHE_OWNED"

#: test files of a minute or more on 2 CPU cores, longest first (the sums of `python -m pytest --durations=0`
#: per file, 2026-12-17): test_train.py leads, as it trains the shared smoke runs
SLOW_FIRST = ("test_train.py", "test_randomize.py", "test_wrappers.py", "test_rundir.py", "test_sweep.py", "test_paper_table.py",
              "test_x11.py", "test_rollout.py",
              "test_envs.py", "test_reference_time.py", "test_sim2sim.py", "test_x11_oracle.py", "test_deploy.py",
              "test_backflip.py", "test_notebook.py", "test_ppo.py", "test_bench_env.py", "test_gait_real.py",
              "test_model.py", "test_packaging.py", "test_reference.py", "test_distributed.py")


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER"):  # a worker: the controller has set (and owns) the folder
        return
    if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="vian_jax_test_jit_")
        os.environ[_OWNED] = os.environ["JAX_COMPILATION_CACHE_DIR"]
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
    if "jax" in sys.modules:  # imported before this hook (a plugin): the environment is read already
        import jax

        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


def pytest_unconfigure(config):
    if not os.environ.get("PYTEST_XDIST_WORKER") and os.environ.get(_OWNED):
        shutil.rmtree(os.environ.pop(_OWNED), ignore_errors=True)


def pytest_collection_modifyitems(config, items):
    """`SLOW_FIRST` files first; each file's tests, and the files not listed, keep their order."""
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(Path(str(item.fspath)).name, len(rank)))


def pytest_report_header(config):
    """What the first minutes look like: the slow files go first, and the first of them trains the
    session's smoke runs before any result comes back."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return None
    return [f"vian_jax: the files of minutes run first ({', '.join(SLOW_FIRST[:4])}, ...); test_train.py trains the shared"
            " smoke runs, so the first results come after 3 to 6 minutes on 2 CPU cores; the whole suite takes"
            " about 20 to 35 minutes there (README, 'Test')"]
