"""Benchmark: a run's reference phase, the reference itself against its figures.

Builds the run's reference (`vian_jax.learn.runs.build_reference`, the training command's first
phase) three times in one process: the first call (its X-11 programs compiled, or loaded from the
run's compilation cache), a second call (programs in memory), and a third that also draws the
reference's figures (`vian_jax.motion.plots.reference_figures`, what `python -m vian_jax.train`
draws during its training epochs since `vian_jax.learn.train.LaterFigures`).

    python experiments/bench_reference_figures.py [gait=dog ...]   # training overrides; default gait=horse

Prints one line per call and the versions.
"""

from __future__ import annotations

import platform
import sys
import tempfile
import time


def main(argv: list[str]) -> None:
    from vian_jax import cli, config as config_lib

    cli.quiet_third_party()
    from vian_jax.learn import runs

    cfg = config_lib.compose(argv or ["gait=horse"])
    runs.use_compilation_cache(cfg.compilation_cache)
    import jax
    import matplotlib

    with tempfile.TemporaryDirectory() as figures:
        for label, figures_dir in (("first call, no figures", None), ("second call, no figures", None),
                                   ("third call, with the figures", figures)):
            t0 = time.perf_counter()
            runs.build_reference(cfg, figures_dir=figures_dir)
            print(f"{label:<32} {time.perf_counter() - t0:7.2f} s", flush=True)
    print(f"python {platform.python_version()}, jax {jax.__version__} ({jax.devices()[0].platform}),"
          f" matplotlib {matplotlib.__version__}, clip {cfg.clip}")


if __name__ == "__main__":
    main(sys.argv[1:])
