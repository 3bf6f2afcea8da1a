"""experiments/paper_table.py: the rows and jobs, the hierarchical bootstrap, the table of real (smoke)
run folders in both engines, and the one command's table regenerated from its run folders."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from experiments_util import experiment_path, load_experiment
from smoke_run import smoke_run_dir

pt = load_experiment("paper_table")
ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}


def _script(*args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(experiment_path("paper_table")), *args], capture_output=True, text=True,
                          timeout=timeout, env=ENV)


# --------------------------------------------------------------------------------------------- #
# Rows, parts and jobs


def test_rows_and_their_overrides():
    assert pt.parse_row("vian:horse:time") == ("vian", "horse", "time")
    assert pt.parse_row("rl:real_clips/dog_pace.csv") == ("rl", "real_clips/dog_pace.csv", None)
    assert pt.parse_row("backflip") == ("vian", "backflip", None)
    for bad in ("vian", "ppo:horse", "vian:horse:phase"):
        with pytest.raises(ValueError, match="VARIANT:CLIP"):
            pt.parse_row(bad)
    assert pt.clip_overrides("dog") == ["gait=dog"] and pt.clip_overrides("a/b.csv") == ["clip=a/b.csv"]
    assert pt.clip_overrides("backflip") == ["task=backflip"]


def test_parts_are_contiguous_near_equal_and_cover_the_jobs():
    jobs = list(range(20))
    parts = [pt.split_part(jobs, k, 3) for k in (1, 2, 3)]
    assert [len(p) for p in parts] == [7, 7, 6] and sum(parts, []) == jobs
    assert [len(pt.split_part(list(range(3)), k, 4)) for k in (1, 2, 3, 4)] == [1, 1, 1, 0]
    assert pt.parse_part("2/3") == (2, 3)
    for bad in ("0/3", "4/3", "3", "a/b"):
        with pytest.raises(ValueError, match="K/N"):
            pt.parse_part(bad)


def test_the_default_jobs_are_the_papers_rows_on_five_seeds_and_the_flip_on_three(tmp_path):
    jobs = pt.plan_jobs(pt.DEFAULT_ROWS, [0, 1, 2, 3, 4], [0, 1, 2], tmp_path, ["ppo.num_timesteps=20000000"])
    names = [j.run_dir.name for j in jobs]
    assert len(jobs) == 4 * 5 + 2 + 3 and len(set(names)) == len(names)
    assert names[:3] == ["dog_x11_cycle", "dog_rl_time_seed-0", "dog_vian_cycle_seed-0"]  # clip, seed, then row
    assert sum(n.startswith("horse_vian_cycle_seed-") for n in names) == 5
    assert sum(n.startswith("horse_rl_time_seed-") for n in names) == 5
    assert [n for n in names if n.startswith("backflip")] == [f"backflip_vian_cycle_seed-{s}" for s in range(3)]
    rl = next(j for j in jobs if j.run_dir.name == "horse_rl_time_seed-3")
    assert rl.overrides == ["gait=horse", "variant=rl", "seed=3", "ppo.num_timesteps=20000000"]
    assert rl.log == tmp_path / "logs" / "horse_rl_time_seed-3.log"
    # the gaits' learned rows in three calls: the first holds both variants of the dog's first seeds
    learned = pt.plan_jobs(["vian:horse", "rl:horse", "vian:dog", "rl:dog"], [0, 1, 2, 3, 4], [0], tmp_path, [])
    first = [j.run_dir.name for j in pt.split_part(learned, 1, 3)]
    assert first == ["horse_vian_cycle_seed-0", "horse_rl_time_seed-0", "horse_vian_cycle_seed-1", "horse_rl_time_seed-1",
                     "horse_vian_cycle_seed-2", "horse_rl_time_seed-2", "horse_vian_cycle_seed-3"]


def test_an_override_that_does_not_compose_fails_before_any_job_runs(tmp_path):
    proc = _script("--runs", str(tmp_path / "runs"), "--rows", "vian:horse", "ppo.no_such_field=1", timeout=300)
    last = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode == 2 and last.startswith("[vian_jax] error: ppo.no_such_field=1: ppo has no field"), proc.stderr[-2000:]
    assert not (tmp_path / "runs").exists()
    bad = _script("--stored", timeout=300)
    assert bad.returncode != 0 and "needs --from-runs" in bad.stderr
    empty = _script("--from-runs", str(tmp_path), timeout=300)
    assert empty.returncode == 2 and empty.stderr.strip().endswith("there") and "no run folder" in empty.stderr


def test_a_job_is_recorded_once_when_it_has_ended(tmp_path):
    from vian_jax.learn.sweep import Job

    job = Job(overrides=[], run_dir=tmp_path / "run", log=tmp_path / "run.log")
    job.run_dir.mkdir()
    (job.run_dir / "config.yaml").write_text("task: gait\n")
    written: set[str] = set()
    for returncode, c_engine, ended in ((None, None, False), (0, None, False), (0, 0, True)):
        job.returncode, job.c_engine_returncode = returncode, c_engine
        assert pt.finished(job) is ended
        pt.record_runs([job], "python experiments/paper_table.py --rows vian:horse", 3, written)
        assert (job.run_dir / pt.RECORD).is_file() is ended
    record = json.loads((job.run_dir / pt.RECORD).read_text())
    assert record["command"] == "python experiments/paper_table.py --rows vian:horse" and record["at_once"] == 3
    assert record["returncode"] == 0 and record["c_engine_returncode"] == 0 and written == {str(job.run_dir)}
    (job.run_dir / pt.RECORD).unlink()
    pt.record_runs([job], "another command", 3, written)  # recorded once only
    assert not (job.run_dir / pt.RECORD).exists()
    failed = Job(overrides=[], run_dir=tmp_path / "failed", log=tmp_path / "failed.log", returncode=1)
    assert pt.finished(failed)  # a training that failed has no C-engine stage to wait for
    skipped = Job(overrides=[], run_dir=tmp_path / "x11", log=tmp_path / "x11.log", returncode=0, c_engine_skipped="no policy")
    assert pt.finished(skipped)


# --------------------------------------------------------------------------------------------- #
# The hierarchical bootstrap


def _frequencies(means: np.ndarray, values) -> list[float]:
    return [float(np.mean(np.isclose(means, v))) for v in values]


def test_the_bootstrap_resamples_the_trials_of_a_seed():
    """One seed with trials 1, 0: two trials drawn with replacement average 0, 0.5, 1 with chances 1/4, 1/2, 1/4."""
    means = pt.hierarchical_means([[1.0, 0.0]], 40_000, np.random.default_rng(3))
    assert _frequencies(means, (0.0, 0.5, 1.0)) == pytest.approx([0.25, 0.5, 0.25], abs=0.01)


def test_the_bootstrap_resamples_the_seeds():
    """Two seeds whose trials agree (all 1, all 0): only the seeds' draw varies, 0, 0.5, 1 at 1/4, 1/2, 1/4.
    A seed of one trial beside one of three weighs as much: the mean is over seeds, not trials."""
    for groups in ([[1.0, 1.0], [0.0, 0.0]], [[1.0], [0.0, 0.0, 0.0]]):
        means = pt.hierarchical_means(groups, 40_000, np.random.default_rng(4))
        assert _frequencies(means, (0.0, 0.5, 1.0)) == pytest.approx([0.25, 0.5, 0.25], abs=0.01), groups


def test_the_bootstrap_resamples_seeds_then_trials():
    """Two seeds with trials 1, 0 each: each drawn seed averages 0, 1/2, 1 (1/4, 1/2, 1/4), and the two
    drawn seeds' mean is 0, 1/4, 1/2, 3/4, 1 with chances 1/16, 4/16, 6/16, 4/16, 1/16."""
    means = pt.hierarchical_means([[1.0, 0.0], [1.0, 0.0]], 40_000, np.random.default_rng(5))
    assert _frequencies(means, (0.0, 0.25, 0.5, 0.75, 1.0)) == pytest.approx(np.array([1, 4, 6, 4, 1]) / 16, abs=0.01)


def test_the_difference_and_its_interval():
    # every trial agrees: the interval has no width
    d = pt.bootstrap_difference([[1.0] * 20] * 5, [[0.0] * 20] * 5)
    assert (d["difference"], d["low"], d["high"]) == (1.0, 1.0, 1.0) and d["seeds"] == [5, 5]
    # a: one seed, trials 1, 0 (resampled: 0, 0.5, 1 at 1/4, 1/2, 1/4); b: always 0. The 2.5 % and 97.5 %
    # points of that distribution are 0 and 1; the difference itself is 0.5.
    d = pt.bootstrap_difference([[1.0, 0.0]], [[0.0]], n_boot=20_000, seed=7)
    assert (d["difference"], d["low"], d["high"]) == (0.5, 0.0, 1.0)
    # the mean over seeds of each seed's trial mean, not over all trials: (1 + 0) / 2 - 0
    assert pt.bootstrap_difference([[1.0], [0.0, 0.0, 0.0]], [[0.0]])["difference"] == 0.5
    # one generator seed, one answer; another seed, another draw
    again = pt.bootstrap_difference([[1.0, 0.0, 1.0], [0.0, 1.0]], [[0.0, 1.0]], n_boot=500, seed=1)
    assert again == pt.bootstrap_difference([[1.0, 0.0, 1.0], [0.0, 1.0]], [[0.0, 1.0]], n_boot=500, seed=1)
    groups = [[0.1, 0.5, 0.9], [0.3, 0.7]]
    assert not np.array_equal(pt.hierarchical_means(groups, 50, np.random.default_rng(1)),
                              pt.hierarchical_means(groups, 50, np.random.default_rng(2)))
    with pytest.raises(ValueError, match="at least one trial"):
        pt.hierarchical_means([[1.0], []], 10, np.random.default_rng(0))


# --------------------------------------------------------------------------------------------- #
# The one command on the CPU (smoke trainings), and the table regenerated from its run folders


@pytest.fixture(scope="module")
def command_runs(tmp_path_factory):
    """`paper_table.py --rows x11:horse vian:horse --seeds 0 --par 2 preset=smoke`: an open-loop X11 run
    and a smoke-trained VIAN run (evaluated in both engines) at once, then the table."""
    base = tmp_path_factory.mktemp("paper_table")
    proc = _script("--out", str(base / "table.md"), "--runs", str(base / "runs"), "--rows", "x11:horse", "vian:horse",
                   "--seeds", "0", "--par", "2", "preset=smoke", timeout=1500)
    return base, proc


@pytest.mark.slow
def test_the_command_trains_evaluates_both_engines_and_its_table_regenerates_from_the_folders(command_runs):
    base, proc = command_runs
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    runs = base / "runs"
    vian, x11 = runs / "horse_vian_cycle_seed-0", runs / "horse_x11_cycle"
    assert (vian / "eval_engine-mujoco.json").is_file() and not (x11 / "eval_engine-mujoco.json").exists()
    assert (vian / "policy.onnx").is_file() and not (x11 / "policy").exists()
    record = json.loads((vian / pt.RECORD).read_text())
    assert record["command"].startswith("python experiments/paper_table.py --out ") and record["command"].endswith("preset=smoke")
    assert record["at_once"] == 2 and record["returncode"] == 0 and record["c_engine_returncode"] == 0
    table = (base / "table.md").read_text()
    assert table.startswith(pt.BEGIN) and table.rstrip().endswith(pt.END) and table in proc.stdout
    mjx = json.loads((vian / "eval.json").read_text())
    engine = json.loads((vian / "eval_engine-mujoco.json").read_text())
    lines = table.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("| VIAN(horse) |"))
    assert lines[k] == (f"| VIAN(horse) | cycle | 0 | MJX | {mjx['success_rate']:.2f} | {mjx['mean_speed']:.3f} | "
                        f"{mjx['mean_stamp_consistency']:.3f} | {mjx['mean_movement_consistency']:.3f} | 0.75 / 0.48 / 0.08 / 0.42 |")
    assert lines[k + 1] == (f"|  |  |  | C engine | {engine['success_rate']:.2f} | {engine['mean_speed']:.3f} | "
                            f"{engine['mean_stamp_consistency']:.3f} | {engine['mean_movement_consistency']:.3f} |  |")
    x = next(i for i, line in enumerate(lines) if line.startswith("| X11(horse) |"))
    assert "| open loop | MJX |" in lines[x] and "| C engine | not run (open loop, no policy) |" in lines[x + 1]
    timings = json.loads((vian / "timings.json").read_text())
    assert f"- Commit: {timings['commit']}" in lines and f"- Card: {timings['device']}; trainings at once: 2" in lines
    assert f"jax {timings['versions']['jax']}" in table and f"      {record['command']}" in lines
    assert f"- Date (UTC): {record['date']}" in lines
    assert str(base) not in table.replace(record["command"], "")  # no folder of this machine but in the command
    # the same table, number for number, from the run folders
    again = _script("--out", str(base / "again.md"), "--from-runs", str(runs), "--stored", timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert (base / "again.md").read_text() == table
    assert (base / "again.json").read_text() == (base / "table.json").read_text()
    # a second command into the same folders refuses before it trains
    twice = _script("--out", str(base / "twice.md"), "--runs", str(runs), "--rows", "x11:horse", "preset=smoke", timeout=300)
    assert twice.returncode == 2 and "run folders exist already" in twice.stderr and not (base / "twice.md").exists()


def _row_copy(src: Path, dst: Path, *, variant: str, seed: int, successes: list[bool] | None = None) -> Path:
    """A copy of a real run folder as another row's seed: its config.yaml's variant and seed (and the
    reference indexing, time for rl), and where given its eval.json trials' success (the summary with them)."""
    shutil.copytree(src, dst)
    cfg = (dst / "config.yaml").read_text()
    cfg = cfg.replace("variant: vian", f"variant: {variant}").replace("\nseed: 0\n", f"\nseed: {seed}\n")
    if variant == "rl":
        cfg = cfg.replace("  index: cycle\n", "  index: time\n")
    (dst / "config.yaml").write_text(cfg)
    from vian_jax.learn import runs

    runs.record_files(dst, "config.yaml")  # the copy stands for a run trained so: its manifest says so too
    if successes is not None:
        res = json.loads((dst / "eval.json").read_text())
        for trial, ok in zip(res["trials"], successes, strict=True):
            trial["success"] = ok
        res["success_rate"] = float(np.mean(successes))
        (dst / "eval.json").write_text(json.dumps(res))
    return dst


#: The copies' MJX successes per seed (4 trials a smoke run): VIAN 1.00, 0.75, 0.50; RL 0.25, 0, 0.
VIAN_TRIALS = ([True] * 4, [True, True, True, False], [True, False, True, False])
RL_TRIALS = ([False, False, True, False], [False] * 4, [False] * 4)


@pytest.mark.slow
def test_the_table_of_seeds_rows_engines_significance_and_the_backflip(command_runs, tmp_path_factory, tmp_path):
    base, proc = command_runs
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    vian = base / "runs" / "horse_vian_cycle_seed-0"
    rows = tmp_path / "rows"
    for s in range(3):
        _row_copy(vian, rows / f"vian_{s}", variant="vian", seed=s, successes=VIAN_TRIALS[s])
        _row_copy(vian, rows / f"rl_{s}", variant="rl", seed=s, successes=RL_TRIALS[s])
    (_row_copy(vian, rows / "vian_3", variant="vian", seed=3) / "eval.json").unlink()  # a run cut off before its evaluation
    shutil.copytree(base / "runs" / "horse_x11_cycle", rows / "x11")
    shutil.copytree(smoke_run_dir(tmp_path_factory, "backflip"), rows / "flip")
    out = tmp_path / "paper_table.md"
    out.write_text(f"# Table II\n\nintroduction\n\n{pt.BEGIN}\nthe table of last time\n{pt.END}\n\n## History\n\nkept as it was\n")
    done = _script("--out", str(out), "--from-runs", str(rows), "--stored", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    text = out.read_text()
    assert text.startswith("# Table II\n\nintroduction\n\n" + pt.BEGIN) and text.endswith(f"{pt.END}\n\n## History\n\nkept as it was\n")
    assert "the table of last time" not in text and text.count(pt.BEGIN) == 1
    lines = text.splitlines()
    engine = json.loads((vian / "eval_engine-mujoco.json").read_text())
    v = lines.index(next(line for line in lines if line.startswith("| VIAN(horse) |")))
    assert lines[v].startswith("| VIAN(horse) | cycle | 0-2 | MJX | 0.75 (0.50–1.00) |"), lines[v]  # 1.00, 0.75, 0.50
    assert lines[v + 1].startswith(f"|  |  |  | C engine | {engine['success_rate']:.2f} |")  # three copies alike: one value
    r = lines.index(next(line for line in lines if line.startswith("| RL(horse) |")))
    assert lines[r].startswith("| RL(horse) | time | 0-2 | MJX | 0.08 (0.00–0.25) |") and lines[r].endswith("| 0.55 / 0.42 / 0.06 / 0.41 |")
    assert r < lines.index(next(line for line in lines if line.startswith("| X11(horse) |"))) < v  # the paper's order
    flip = json.loads((rows / "flip" / "eval.json").read_text())
    f = lines.index(next(line for line in lines if line.startswith("| VIAN(backflip) |")))
    assert lines[f].startswith(f"| VIAN(backflip) |  | 0 | MJX | {flip['success_rate']:.2f} | {flip['mean_max_rotation']:.2f} |")
    assert "the first time an agile robot has completed the backflip task with DRL" in lines[f]
    assert lines[f + 1].startswith("|  |  |  | C engine | not measured |")
    # VIAN - RL: (1 + 0.75 + 0.5) / 3 - 0.25 / 3 = 0.67 in MJX, with the bootstrap's interval; none in the C engine
    sig = next(line for line in lines if line.startswith("- **VIAN - RL (horse)**"))
    expected = pt.bootstrap_difference([[float(x) for x in t] for t in VIAN_TRIALS], [[float(x) for x in t] for t in RL_TRIALS],
                                       **pt.BOOTSTRAP)
    assert expected["difference"] == pytest.approx(2 / 3)
    assert f"MJX: success +0.67 (95% interval {expected['low']:+.2f} to {expected['high']:+.2f}: above 0)" in sig, sig
    assert "C engine: success +0.00 (95% interval +0.00 to +0.00: includes 0)" in sig  # the copies' C engine trials agree
    assert sig.endswith("the paper: success +0.20, speed +0.06 m/s.")
    assert "- Left out, not evaluated (no eval.json): vian_3" in lines
    data = json.loads(out.with_suffix(".json").read_text())
    assert [r["row"] for r in data["rows"]] == ["gait:rl:horse:time", "gait:x11:horse:cycle", "gait:vian:horse:cycle",
                                                "backflip:vian:backflip:cycle"]
    assert data["significance"][0]["engines"]["mjx"]["success"] == expected


@pytest.mark.slow
def test_from_runs_evaluates_again_beside_the_runs_own_results(command_runs, tmp_path):
    base, proc = command_runs
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    run = shutil.copytree(base / "runs" / "horse_vian_cycle_seed-0", tmp_path / "run")
    own = (run / "eval.json").read_text()
    done = _script("--out", str(tmp_path / "t.md"), "--from-runs", str(run), timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (run / "eval.json").read_text() == own
    again = json.loads((run / "eval_paper_table.json").read_text())
    row = next(line for line in (tmp_path / "t.md").read_text().splitlines() if line.startswith("| VIAN(horse) |"))
    assert row.startswith(f"| VIAN(horse) | cycle | 0 | MJX | {again['success_rate']:.2f} | {again['mean_speed']:.3f} |")
