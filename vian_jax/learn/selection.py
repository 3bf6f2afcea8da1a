"""Which epoch's policy a run keeps: the best of randomized evaluations during training.

PPO's last epoch is not always its best (a late KL spike can undo a policy that had succeeded). At
the epochs `SelectConfig` names (every `every` epochs, counted back from the last, from `start` of
the training on), `Selection` runs the task's own evaluation protocol on the epoch's parameters, on
trials of `select.seed` (not `eval.seed`: the run's eval.json is then measured on trials that played
no part in the choice), and returns the summary's `select.metric` as the epoch's score;
`vian_jax.learn.ppo.train` keeps the best. With `select.num_trials` unset the trials are as many as
the evaluation's, so both run one compiled program (compiled once, during the epochs on a GPU:
vian_jax.learn.train.LaterEvaluation).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path

from vian_jax.config import TrainConfig
from vian_jax.learn.rundir import read_metrics


def selection_epochs(num_epochs: int, every: int, start: float) -> list[int]:
    """The epochs (1-based) evaluated: the last, and every `every` epochs before it, not before
    `start` of the training (`every` 0: none, the last policy is kept without an evaluation)."""
    if every <= 0:
        return []
    first = max(1, math.ceil(start * num_epochs))
    return sorted(e for e in range(num_epochs, 0, -every) if e >= first) or [num_epochs]


class Selection:
    """`select(report, params) -> score or None` for `vian_jax.learn.ppo.train`.

    `eval_env()` gives the evaluation's env (built or compiled once; `Selection.eval_env` keeps it
    for the evaluation after training). `ppo.train` keeps the best; `report_line` is the line the
    run prints for an evaluated epoch.
    """

    def __init__(self, cfg: TrainConfig, num_epochs: int, eval_env: Callable[[], object]):
        from vian_jax import tasks

        self.cfg = cfg
        self.task = tasks.get(cfg.task)
        self.epochs = set(selection_epochs(num_epochs, cfg.select.every, cfg.select.start))
        self._make_env = eval_env
        self.eval_env = None
        self._cfg = dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, seed=cfg.select.seed))

    @property
    def num_trials(self) -> int:
        return self.cfg.select.num_trials or self.cfg.eval.num_trials

    def __call__(self, report, params) -> float | None:
        if report.epoch not in self.epochs:
            return None
        from vian_jax.learn import policy as policy_lib

        if self.eval_env is None:
            self.eval_env = self._make_env()
        policy = policy_lib.make_jax_policy(policy_lib.as_loaded(params), self.eval_env, self.cfg,
                                            deterministic=self.cfg.eval.deterministic)
        results = self.task.evaluate(self.eval_env, policy, self._cfg, self.num_trials)
        metric = self.cfg.select.metric
        if metric not in results:
            summary = sorted(k for k, v in results.items() if isinstance(v, (int, float)))
            raise ValueError(f"select.metric={metric!r}: not a measure of task {self.cfg.task}'s evaluation; expected one of {summary}")
        return float(results[metric])

    def report_line(self, report) -> str | None:
        """The line for an epoch `ppo.train` scored (None for the others): its score, and whether it is
        the best so far (`select/best_epoch`, ppo's record of the policy kept, resumed runs included)."""
        if "select/score" not in report.metrics:
            return None
        best = report.metrics.get("select/best_epoch") == report.epoch
        return (f"[vian_jax] selection at epoch {report.epoch}: {self.cfg.select.metric} {report.metrics['select/score']:.2f}"
                f" over {self.num_trials} trials{' (best so far)' if best else ''}")

    def record(self, run_dir: Path, best: dict, last_epoch: int) -> dict:
        """RUN_DIR/selection.json: the rule, every evaluation of the run (earlier processes' from
        metrics.jsonl, for a resumed run) and the epoch kept."""
        history = [{"epoch": row["epoch"], "env_steps": row["env_steps"], "score": row["select/score"]}
                   for row in read_metrics(run_dir / "metrics.jsonl") if "select/score" in row]
        out = {"metric": self.cfg.select.metric, "num_trials": self.num_trials, "seed": self.cfg.select.seed,
               "epochs_evaluated": sorted(self.epochs), "kept": best, "last_epoch": last_epoch,
               "evaluations": history}
        (run_dir / "selection.json").write_text(json.dumps(out, indent=2))
        return out

