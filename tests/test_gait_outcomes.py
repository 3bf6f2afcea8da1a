"""The gait evaluation's failure causes: each trial's outcome and path, their counts, the line and the figure."""

import json

import numpy as np

from vian_jax.learn.runs import write_results
from vian_jax.tasks.gait.record import failures_line, format_table, summarize, trial_metrics, trial_path


def _traj() -> dict:
    """Four trials of 10 steps at dt 0.1 s, distance 1 m, corridor 0.5 m, built by hand:
    0 reaches x = 1 at step 4; 1 falls (done) at step 2 at x 0.3; 2 strays to y = 0.6 at step 3;
    3 walks slowly and never gets there."""
    steps, n = 10, 4
    x = np.zeros((steps, n))
    y = np.zeros((steps, n))
    x[:, 0] = np.arange(steps) * 0.25  # 1.0 at step 4
    x[:, 1] = np.arange(steps) * 0.15  # 0.3 at step 2, then it falls
    x[:, 2] = np.arange(steps) * 0.1
    y[:, 2] = np.arange(steps) * 0.2  # 0.6 > 0.5 at step 3
    x[:, 3] = np.arange(steps) * 0.05
    done = np.zeros((steps, n))
    done[2:, 1] = 1.0
    alive = np.ones((steps, n))
    alive[3:, 1] = 0.0
    return {"xy": np.stack([x, y], -1), "alive": alive, "done": done, "stamp": np.ones((steps, n)),
            "motion": np.ones((steps, n)), "motion_weight": np.ones((steps, n)), "out_of_corridor": np.zeros((steps, n))}


def test_each_trial_says_how_it_ended_and_where_it_went():
    trials = trial_metrics(_traj(), 0.1, 1.0, 0.5)
    assert [t["outcome"] for t in trials] == ["success", "fell", "left_corridor", "out_of_time"]
    assert [t["fell"] for t in trials] == [False, True, False, False]
    # the path: every 0.25 s -> every 2 or 3 steps (round(2.5) = 2), and the last step
    assert trial_path(_traj()["xy"][:, 0], 4, 0.1) == [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]]
    assert trials[1]["path"][-1] == [0.3, 0.0]  # where it fell
    assert trials[2]["path"][-1] == [0.3, 0.6]  # where it left the corridor
    assert trials[3]["path"][-1] == [0.45, 0.0]  # at the time limit (step 9)
    s = summarize(trials)
    assert s["success_rate"] == 0.25 and s["failures"] == {"fell": 1, "left_corridor": 1, "out_of_time": 1}


def test_the_failures_line_counts_each_cause_with_where_it_ended():
    trials = [{"success": False, "fell": True, "left_corridor": False, "distance": d} for d in (2.7, 4.4)]
    trials += [{"success": False, "fell": False, "left_corridor": True, "distance": d} for d in (4.9, 2.7, 3.0, 3.3)]
    trials += [{"success": True, "fell": False, "left_corridor": False, "distance": 10.0}]  # no "outcome": older files
    assert failures_line({"trials": trials}) == (
        "failures: fell 2 (at 2.7, 4.4 m), left the corridor 4 (at 2.7-4.9 m), out of time 0")


def test_an_evaluation_writes_its_trials_figure_beside_it(tmp_path):
    trials = trial_metrics(_traj(), 0.1, 1.0, 0.5)
    results = {"task": "gait", "clip": "horse_walk", "variant": "vian",
               "protocol": {"distance_m": 1.0, "corridor_m": 0.5, "time_limit_s": 1.0, "steps_x_m": [0.2, 0.6]},
               **summarize(trials), "trials": trials}
    out = write_results(results, tmp_path / "eval.json")
    assert json.loads(out.read_text())["failures"] == {"fell": 1, "left_corridor": 1, "out_of_time": 1}
    png = tmp_path / "eval_trials.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    table = format_table(results)
    assert table.splitlines()[-1] == "failures: fell 1 (at 0.3 m), left the corridor 1 (at 0.3 m), out of time 1 (at 0.5 m)"


def test_the_step_field_of_the_protocol_spans_the_widest_steps():
    import dataclasses

    from vian_jax.tasks.gait.env import GaitConfig
    from vian_jax.tasks.gait.record import steps_span

    # 10 steps of at most 0.23 m (Table I), each followed by as long a gap, from x = 0.5 m: 0.5 + 19 * 0.23
    assert steps_span(GaitConfig()) == [0.5, 4.87]
    assert steps_span(dataclasses.replace(GaitConfig(), scene="flat")) is None


def test_the_last_line_never_claims_success_below_the_target():
    from vian_jax.learn.train import verdict

    failures = {"fell": 3, "left_corridor": 0, "out_of_time": 0}
    assert verdict({"success_rate": 0.85, "failures": failures}, 0.95) == "success 0.85 in MJX (fell 3): BELOW its target 0.95"
    assert verdict({"success_rate": 0.95, "failures": {"fell": 1}}, 0.95) == "success 0.95 in MJX, at its target 0.95 or better"
    assert verdict({"success_rate": 0.8}, 0.9) == "success 0.80 in MJX: BELOW its target 0.9"  # a task without causes


def test_an_evaluation_target_outside_zero_to_one_is_refused():
    import pytest

    from vian_jax import config as config_lib

    from vian_jax.learn import runs

    with pytest.raises(ValueError, match=r"eval.target=1.5: expected a success rate in \(0, 1\]"):
        runs.resolved_eval(config_lib.compose(["eval.target=1.5"]))
    assert runs.resolved_eval(config_lib.compose([])).target == 0.95
    assert runs.resolved_eval(config_lib.compose(["task=backflip"])).target == 0.9
