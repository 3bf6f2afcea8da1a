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
* reference: reading the clip, X-11 (compiled on first use), figures.
* env: the MJX model and the environment.
* setup: inside `ppo.train`: the training wrappers, one randomized model per environment, the first
  reset (compiled), the networks.
* compile: the training epoch, compiled ahead of time.
* epochs: the training epochs themselves (environment steps and PPO updates).
* checkpoints: the checkpoint saves after each epoch (complete on disk before the epoch is reported).
* save, plots, evaluation: the policy's parameters (policy/), training.png, the 10 m protocol;
  `to_evaluated_policy_s` in timings.json is the sum up to here.
* export, video: the robot's file sets (NumPy, ONNX, the controller's) and rollout.mp4.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def process_age() -> float | None:
    """Seconds since this process started (Linux /proc), None where that cannot be read."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, uptime - ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return None


class PhaseTimes:
    """Wall seconds of named phases, in the order first seen (a phase seen twice adds up)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._t0 = time.perf_counter()

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + float(seconds)

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t0)

    def since_created(self) -> float:
        """Wall seconds since this object was made."""
        return time.perf_counter() - self._t0

    def total(self) -> float:
        return sum(self.seconds.values())

    def line(self, until: str | None = None) -> str:
        """One line: each phase's seconds, then the total (of the phases up to and including `until`)."""
        parts, total = [], 0.0
        for name, s in self.seconds.items():
            parts.append(f"{name} {s:.1f} s")
            total += s
            if name == until:
                break
        return " | ".join(parts) + f" | total {total:.1f} s"

    def write(self, path: str | Path, **extra) -> Path:
        """timings.json: {"phases_s": {...}, "total_s": ..., **extra}."""
        path = Path(path)
        path.write_text(json.dumps({"phases_s": {k: round(v, 3) for k, v in self.seconds.items()},
                                    "total_s": round(self.total(), 3), **extra}, indent=2) + "\n")
        return path
