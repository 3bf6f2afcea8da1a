"""Hydra launcher `vian_parallel`: a multirun's jobs as separate ``python -m vian_jax.train`` processes,
several at once on one GPU, then the sweep's seed table (vian_jax.learn.sweep).

Hydra finds it in this namespace package (`hydra_plugins`); vian_jax's conf/config.yaml makes it the
default launcher, so ``python -m vian_jax.train -m gait=horse,dog seed=0,1,2 hydra.launcher.par=3``
trains three runs at a time and writes SWEEP_DIR/table.md.
"""

# (no `from __future__ import annotations`: Hydra's plugin scan runs this module outside sys.modules, where
# dataclasses cannot resolve string annotations)
import logging
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from hydra.core.config_store import ConfigStore
from hydra.core.utils import JobReturn, JobStatus, filter_overrides
from hydra.plugins.launcher import Launcher
from omegaconf import DictConfig, open_dict

log = logging.getLogger(__name__)


@dataclass
class VianParallelLauncherConf:
    _target_: str = "hydra_plugins.vian_jax_launcher.VianParallelLauncher"
    par: int = 1
    """Trainings at a time on the one GPU (each with 0.9/par of its memory)."""
    c_engine: bool = False
    """Also evaluate each trained run in the MuJoCo C engine (on the CPU)."""
    mem_fraction: float = 0.9
    """GPU memory shared out among the `par` trainings."""


ConfigStore.instance().store(group="hydra/launcher", name="vian_parallel", node=VianParallelLauncherConf, provider="vian_jax")


class VianParallelLauncher(Launcher):
    def __init__(self, par: int = 1, c_engine: bool = False, mem_fraction: float = 0.9) -> None:
        super().__init__()
        if int(par) < 1:  # one line, as every bad setting of the train command (not Hydra's instantiation report)
            print(f"[vian_jax] error: hydra.launcher.par={par}: expected a number of trainings at a time >= 1",
                  file=sys.stderr, flush=True)
            raise SystemExit(2)
        self.par, self.c_engine, self.mem_fraction = int(par), bool(c_engine), float(mem_fraction)
        self.config: DictConfig | None = None
        self.hydra_context = None

    def setup(self, *, hydra_context, task_function, config: DictConfig) -> None:
        self.config, self.hydra_context = config, hydra_context

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        from vian_jax.learn import sweep

        assert self.config is not None and self.hydra_context is not None
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        jobs, configs = [], []
        for idx, overrides in enumerate(job_overrides, start=initial_job_idx):
            job_cfg = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
            with open_dict(job_cfg):
                job_cfg.hydra.job.id = job_cfg.hydra.job.num = idx
            # a folder name that is also a plain override value (no '=' or ',': run_dir=... is passed on)
            subdir = re.sub(r"[^A-Za-z0-9._+-]+", "_", str(job_cfg.hydra.sweep.subdir).replace("=", "-")) or f"job{idx}"
            given = list(filter_overrides(overrides))
            jobs.append(sweep.Job(overrides=given, run_dir=sweep_dir / subdir, log=sweep_dir / "logs" / f"{subdir}.log"))
            configs.append(job_cfg)
        print(f"[vian_jax] sweep: {len(jobs)} trainings, {self.par} at a time, in {sweep_dir}", flush=True)
        try:
            sweep.run_jobs(jobs, par=self.par, c_engine=self.c_engine, mem_fraction=self.mem_fraction,
                           echo=lambda line: print(line, flush=True))
        except sweep.SweepStopped as stopped:  # every job it started has ended: the table of those that finished
            self._table(jobs, sweep_dir)
            done = sum(j.returncode == 0 for j in jobs)
            halted = sum(j.returncode is not None and (j.returncode == 130 or j.returncode < 0) for j in jobs)
            failed = sum(j.returncode is not None for j in jobs) - done - halted
            print(f"[vian_jax] interrupted: sweep stopped by {stopped}: {done} of {len(jobs)} runs finished, {halted}"
                  " stopped (continue each with resume=RUN_DIR)" + (f", {failed} failed" if failed else "")
                  + f", {sum(j.returncode is None for j in jobs)} not started; {sweep_dir / 'table.md'}",
                  file=sys.stderr, flush=True)
            raise SystemExit(128 + stopped.signum) from None
        self._table(jobs, sweep_dir)
        failed = [j for j in jobs if j.returncode != 0 or j.c_engine_returncode not in (None, 0)]
        if failed:  # one line, not Hydra's traceback of the first failed job
            print(f"[vian_jax] error: sweep: {len(failed)} of {len(jobs)} runs failed; their logs: "
                  + ", ".join(str(j.log) for j in failed), file=sys.stderr, flush=True)
            raise SystemExit(1)
        return [JobReturn(overrides=job.overrides, cfg=job_cfg, hydra_cfg=job_cfg, working_dir=str(job.run_dir),
                          task_name=str(job_cfg.hydra.job.name), status=JobStatus.COMPLETED, _return_value=str(job.run_dir))
                for job, job_cfg in zip(jobs, configs)]

    @staticmethod
    def _table(jobs: Sequence, sweep_dir: Path) -> None:
        """SWEEP_DIR/table.md of the jobs that finished, naming those that did not with their cause."""
        from vian_jax.learn import sweep

        finished = [j.run_dir for j in jobs if j.returncode == 0]
        summary = sweep.write_table(finished, sweep_dir / "table.md", not_finished=sweep.not_finished(jobs))
        print(sweep.format_table(summary), end="", flush=True)
        print(f"[vian_jax] sweep: {sweep_dir / 'table.md'} ({len(finished)} of {len(jobs)} runs)", flush=True)
