"""The phase clock of a run (vian_jax.learn.timing): phases, and the share of each spent making JAX programs."""

import json
import time

import pytest

from vian_jax.learn.timing import PhaseTimes, union_seconds


def test_union_of_spans_by_hand():
    spans = [(0.0, 2.0), (1.0, 3.0), (5.0, 6.0)]
    assert union_seconds(spans, 0.0, 10.0) == pytest.approx(4.0)  # [0, 3] and [5, 6]
    assert union_seconds(spans, 1.5, 5.5) == pytest.approx(2.0)  # [1.5, 3] and [5, 5.5]
    assert union_seconds([(0.0, 10.0), (2.0, 3.0)], 0.0, 20.0) == pytest.approx(10.0)  # a span inside another
    assert union_seconds([(5.0, 6.0), (0.0, 1.0)], 2.0, 4.0) == 0.0  # none in the window
    assert union_seconds([], 0.0, 1.0) == 0.0


def test_a_phase_keeps_the_seconds_jax_spent_compiling(tmp_path):
    import jax
    import jax.numpy as jnp

    @jax.jit
    def inner(x):
        return jnp.sin(x) * 3.0

    @jax.jit
    def outer(x):  # traced with `inner` inside: its spans overlap and count once
        return inner(x) + jnp.cumsum(x) ** 2

    times = PhaseTimes()
    with times.phase("compile_and_run"):
        jax.block_until_ready(outer(jnp.arange(4099.0)))  # a shape no other test compiles
    with times.phase("run_only"):
        jax.block_until_ready(outer(jnp.arange(4099.0)))  # the same program: no compile
        time.sleep(0.2)
    assert 0.0 < times.jit["compile_and_run"] <= times.seconds["compile_and_run"]
    assert times.jit["run_only"] == 0.0 and times.seconds["run_only"] >= 0.2
    assert "compile_and_run" in times.line() and "(jit " in times.line()
    path = times.write(tmp_path / "timings.json")
    written = json.loads(path.read_text())
    assert written["jit_s"]["compile_and_run"] == pytest.approx(times.jit["compile_and_run"], abs=1e-3)
    assert set(written["phases_s"]) == {"compile_and_run", "run_only"}


def test_later_figures_draw_in_a_thread_and_a_failure_is_one_line(tmp_path, capsys):
    from vian_jax import config as config_lib
    from vian_jax.learn import runs
    from vian_jax.learn.train import LaterFigures

    jobs = []
    runs.build_reference(config_lib.compose(["gait=horse"]), figures_dir=tmp_path / "figs",
                         draw=lambda *job: jobs.append(job))
    (ref, details, _), = jobs
    later = LaterFigures()
    assert later.wait() == []  # nothing asked for
    later.add(ref, details, tmp_path / "figs")
    later.start()
    later.start()  # once only
    paths = later.wait()
    assert sorted(p.name for p in paths) == sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert {"decomposition_x.png", "cycle.png", "motion.png"} <= {p.name for p in paths}

    broken = LaterFigures()
    broken.add(ref, None, tmp_path / "broken")  # no details: the drawing fails
    assert broken.wait() == []  # never started: drawn (and failed) at the wait, the run goes on
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"[vian_jax] figures not written to {tmp_path / 'broken'}: "), err


def test_package_versions_are_read_from_the_installed_metadata():
    from importlib import metadata

    from vian_jax.learn.timing import RECORDED_PACKAGES, package_versions

    versions = package_versions()
    assert set(versions) == {"python", *RECORDED_PACKAGES}
    assert versions["jax"] == metadata.version("jax") and versions["brax"] == metadata.version("brax")
    assert package_versions(("no-such-distribution-here",))["no-such-distribution-here"] is None
