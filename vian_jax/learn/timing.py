"""Where a run's wall time goes: named phases, printed at the end of every run and kept in timings.json.

    times = PhaseTimes()
    with times.phase("reference"):
        ...
    times.add("compile", 22.1)          # a phase measured elsewhere (e.g. inside ppo.train)
    print(times.line())                 # "where the time went: reference 8.0 s | compile 22.1 s | ..."

The phases of `python -m vian_jax.train` (docs/PERF.md, "Where the time goes"):

* start: from the process's start to the training entry point: Python, `import vian_jax.learn.train`
  and what it imports (JAX, ...). Only measured from the command line (`process_age`).
* config: Hydra's composition, the checks of the configuration and of the clip, the run folder.
* reference: reading the clip, X-11 (compiled on first use). Its figures are drawn in a thread
  during the training epochs (`vian_jax.learn.train.LaterFigures`).
* env: the MJX model and the environment.
* setup: inside `ppo.train`: the training wrappers, one randomized model per environment, the first
  reset (compiled), the networks.
* compile: the training epoch, compiled ahead of time.
* epochs: the training epochs themselves (environment steps and PPO updates).
* figures: the wait for the reference's figures after the epochs (what the epochs did not hide).
* checkpoints: the checkpoint saves, every `ppo.checkpoint_every` epochs and after the last (complete on disk
  before the epoch is reported).
* select: the evaluations during training that choose the policy kept (vian_jax.learn.selection).
* save, plots, evaluation: the policy's parameters (policy/), training.png, the 10 m protocol;
  `to_evaluated_policy_s` in timings.json is the sum up to here.
* export, video: the robot's file sets (NumPy, ONNX, the controller's) and rollout.mp4.

Inside each phase timed with `PhaseTimes.phase`, the share that JAX spent making programs (tracing,
lowering to MLIR, and compiling or loading the compiled program from the persistent cache) is kept
too: the printed line says e.g. "evaluation 19.0 s (jit 12.1)", timings.json has "jit_s". It is the
union of the spans JAX reports through `jax.monitoring` (`COMPILE_EVENTS`; a jitted function traced
inside another one is not counted twice), so the rest of the phase is running the programs.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def source_commit() -> str | None:
    """The git commit of the vian_jax source that runs (short hash, "+changes" when the checkout has
    uncommitted changes to tracked files), None outside a git checkout (an installed wheel)."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+changes" if dirty else "")


#: The distributions whose versions a run records (timings.json "versions"; the sweep table shows those
#: that differ between its rows).
RECORDED_PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "orbax-checkpoint", "numpy",
                     "onnx", "onnxruntime")


def package_versions(names: tuple[str, ...] = RECORDED_PACKAGES) -> dict[str, str | None]:
    """{"python": ..., name: installed version or None} for `names` (distribution names), read from the
    installed metadata (nothing is imported)."""
    import platform
    from importlib import metadata

    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def process_age() -> float | None:
    """Seconds since this process started (Linux /proc), None where that cannot be read."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, uptime - ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return None


#: The `jax.monitoring` time spans of making a program: tracing, lowering, compiling (or a cache load).
COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
                  "/jax/core/compile/backend_compile_duration")


def union_seconds(spans, t0: float, t1: float) -> float:
    """Length of the union of the (start, end) `spans`, each clipped to [t0, t1]."""
    total, reach = 0.0, t0
    for start, end in sorted(spans):
        start, end = max(start, reach), min(end, t1)
        if end > start:
            total += end - start
            reach = end
    return total


class CompileSpans:
    """The spans of `COMPILE_EVENTS` that JAX reports, from every thread, once `listen` has run."""

    def __init__(self) -> None:
        self.spans: list[tuple[float, float]] = []
        self._lock = threading.Lock()
        self._listening = False

    def __call__(self, event: str, start: float, end: float, **_) -> None:
        if event in COMPILE_EVENTS:
            with self._lock:
                self.spans.append((start, end))

    def listen(self) -> bool:
        """Registers with `jax.monitoring` where JAX is imported (this module never imports it); True when listening."""
        if not self._listening and "jax" in sys.modules:
            from jax import monitoring

            monitoring.register_event_time_span_listener(self)
            self._listening = True
        return self._listening

    def seconds(self, t0: float, t1: float) -> float:
        """Seconds of [t0, t1] (`time.time()`, JAX's clock of the spans) spent making programs."""
        with self._lock:
            spans = list(self.spans)
        return union_seconds(spans, t0, t1)


COMPILE_SPANS = CompileSpans()


class PhaseTimes:
    """Wall seconds of named phases, in the order first seen (a phase seen twice adds up), and of
    each `phase`'s seconds the share JAX spent making programs (`jit`)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.jit: dict[str, float] = {}
        self._t0 = time.perf_counter()

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + float(seconds)

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        t0, wall0 = time.perf_counter(), time.time()
        listening = COMPILE_SPANS.listen()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t0)
            if listening or COMPILE_SPANS.listen():  # JAX imported inside the phase: its later spans count
                self.jit[name] = self.jit.get(name, 0.0) + COMPILE_SPANS.seconds(wall0, time.time())

    def since_created(self) -> float:
        """Wall seconds since this object was made."""
        return time.perf_counter() - self._t0

    def total(self) -> float:
        return sum(self.seconds.values())

    def line(self, until: str | None = None) -> str:
        """One line: each phase's seconds, then the total (of the phases up to and including `until`)."""
        parts, total = [], 0.0
        for name, s in self.seconds.items():
            jit = self.jit.get(name, 0.0)
            parts.append(f"{name} {s:.1f} s" + (f" (jit {jit:.1f})" if jit >= 0.05 else ""))
            total += s
            if name == until:
                break
        return " | ".join(parts) + f" | total {total:.1f} s"

    def write(self, path: str | Path, **extra) -> Path:
        """timings.json: {"phases_s": {...}, "jit_s": {...}, "total_s": ..., **extra}."""
        from vian_jax.learn import rundir

        path = Path(path)
        rundir.write_text_atomic(path, json.dumps({"phases_s": {k: round(v, 3) for k, v in self.seconds.items()},
                                                   "jit_s": {k: round(v, 3) for k, v in self.jit.items()},
                                                   "total_s": round(self.total(), 3), **extra}, indent=2) + "\n")
        return path
