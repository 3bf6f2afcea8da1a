"""Seed tables: the policy-selection schedule, the table of run folders, and Hydra's multirun through the
project's launcher (two smoke trainings at once, then SWEEP_DIR/table.md)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from smoke_run import GAIT_ARGS

from vian_jax.learn import sweep
from vian_jax.learn.selection import selection_epochs


def test_selection_epochs_count_back_from_the_last():
    assert selection_epochs(62, 5, 0.5) == [32, 37, 42, 47, 52, 57, 62]
    assert selection_epochs(10, 3, 0.0) == [1, 4, 7, 10]
    assert selection_epochs(2, 5, 0.5) == [2]  # the last epoch is always scored
    assert selection_epochs(62, 0, 0.5) == []  # off: the last policy is kept unscored


def _run_folder(root: Path, name: str, *, seed: int, clip: str = "horse_walk", lr: float = 1e-3, mjx: float,
                engine: float | None, seconds: float, epoch: int) -> Path:
    run = root / name
    run.mkdir(parents=True)
    cfg = {"task": "gait", "clip": clip, "variant": "vian", "seed": seed, "run_dir": str(run),
           "ppo": {"learning_rate": lr, "num_timesteps": 30_000_000}}
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    (run / "eval.json").write_text(json.dumps({"success_rate": mjx, "mean_speed": 0.5}))
    if engine is not None:
        (run / "eval_engine-mujoco.json").write_text(json.dumps({"success_rate": engine}))
    (run / "timings.json").write_text(json.dumps({"to_evaluated_policy_s": seconds, "device": "1 x NVIDIA H200",
                                                  "jax": "0.11.2", "commit": "abc1234"}))
    (run / "selection.json").write_text(json.dumps({"kept": {"epoch": epoch}, "last_epoch": 62}))
    return run


def test_the_table_has_one_row_per_configuration_with_mean_min_and_max_over_seeds(tmp_path):
    _run_folder(tmp_path, "a0", seed=0, mjx=0.9, engine=1.0, seconds=120, epoch=62)
    _run_folder(tmp_path, "a1", seed=1, mjx=1.0, engine=0.95, seconds=130, epoch=57)
    _run_folder(tmp_path, "a2", seed=2, mjx=0.95, engine=None, seconds=125, epoch=62)
    _run_folder(tmp_path, "b0", seed=0, lr=3e-4, mjx=0.5, engine=None, seconds=100, epoch=42)
    summary = sweep.write_table(sweep.find_runs([tmp_path]), tmp_path / "table.md")
    rows = {r["row"]: r for r in summary["rows"]}
    assert set(rows) == {"gait horse_walk vian ppo.learning_rate=0.001", "gait horse_walk vian ppo.learning_rate=0.0003"}
    a = rows["gait horse_walk vian ppo.learning_rate=0.001"]
    assert a["seeds"] == [0, 1, 2]
    assert a["success_mjx"] == pytest.approx({"mean": 0.95, "min": 0.9, "max": 1.0, "n": 3})
    assert a["success_c_engine"] == pytest.approx({"mean": 0.975, "min": 0.95, "max": 1.0, "n": 2})  # seed 2 not evaluated
    assert a["to_evaluated_policy_s"]["mean"] == pytest.approx(125.0)
    table = (tmp_path / "table.md").read_text()
    assert "| gait horse_walk vian ppo.learning_rate=0.001 | 0,1,2 | 0.95 (0.90-1.00) | 0.97 (0.95-1.00) |" in table
    assert "commit: abc1234; card: 1 x NVIDIA H200; jax: 0.11.2" in table
    assert json.loads((tmp_path / "table.json").read_text())["rows"][0]["runs"]


def test_the_command_refuses_a_folder_without_runs(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "vian_jax.sweep", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode != 0
    assert proc.stderr.strip().count("\n") == 0 and "no run folder" in proc.stderr, proc.stderr


@pytest.mark.slow
def test_multirun_trains_two_seeds_at_once_and_writes_the_table(tmp_path):
    sweep_dir = tmp_path / "sweep"
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "vian_jax.train", "-m", *GAIT_ARGS, "preset=smoke", "seed=0,1",
           "hydra.launcher.par=2", f"hydra.sweep.dir={sweep_dir}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1500, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "2 trainings, 2 at a time" in proc.stdout
    runs = sorted(p for p in sweep_dir.iterdir() if (p / "config.yaml").exists())
    assert [yaml.safe_load((r / "config.yaml").read_text())["seed"] for r in runs] == [0, 1]
    for run in runs:
        assert (run / "eval.json").exists() and (run / "selection.json").exists() and (run / "policy_last").is_dir()
        assert "done in" in (sweep_dir / "logs" / f"{run.name}.log").read_text()
    # both ran at once: the second started before the first ended
    lines = [line for line in proc.stdout.splitlines() if line.startswith("[vian_jax] sweep: ")]
    started = [i for i, line in enumerate(lines) if ": started " in line]
    ended = [i for i, line in enumerate(lines) if ": done " in line]
    assert len(started) == len(ended) == 2 and started[1] < ended[0], lines
    table = (sweep_dir / "table.md").read_text()
    assert "| gait horse_walk vian | 0,1 |" in table, table
    assert table in proc.stdout


def test_a_launcher_setting_out_of_range_is_one_error_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "vian_jax.train", "-m", "gait=horse", "preset=smoke", "seed=0,1",
                           "hydra.launcher.par=0", f"hydra.sweep.dir={tmp_path / 'sweep'}"], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stderr.strip().splitlines() == ["[vian_jax] error: hydra.launcher.par=0: expected a number of trainings at a time >= 1"]
    assert not (tmp_path / "sweep").exists()


def test_a_run_whose_export_failed_is_a_row_with_its_mjx_result_and_no_c_engine(tmp_path):
    """The training ended done with its policy and eval.json; its export failed (timings.json
    failed_steps): the table keeps its MJX success, marks the C engine 'export failed' and says why."""
    run = _run_folder(tmp_path, "a0", seed=0, mjx=0.95, engine=None, seconds=120, epoch=62)
    timings = json.loads((run / "timings.json").read_text())
    cause = "TypeError: Var.__init__() takes 2 positional arguments but 4 were given"
    (run / "timings.json").write_text(json.dumps({**timings, "failed_steps": {"export": cause}}))
    assert sweep.export_failure(run) == cause
    summary = sweep.summarize(sweep.find_runs([tmp_path]))
    table = sweep.format_table(summary)
    row = next(line for line in table.splitlines() if line.startswith("| gait horse_walk vian |"))
    assert "| 0.95 | export failed | 0: 0.95/- |" in row, row
    assert f"seed 0: export failed ({cause}); no C-engine evaluation" in row
    (run / "policy.onnx").write_bytes(b"written since by python -m vian_jax.export")
    assert sweep.export_failure(run) is None


def test_seeds_whose_export_failed_alike_share_one_note(tmp_path):
    """Five seeds refused by the parity check, each with its own difference (as on a GPU whose JAX policy
    ran in TF32): one note naming the five seeds, not five copies of the message."""
    for seed, diff in enumerate((0.00655, 0.00315, 0.00555, 0.00606, 0.00473)):
        run = _run_folder(tmp_path, f"a{seed}", seed=seed, mjx=1.0, engine=None, seconds=120, epoch=62)
        timings = json.loads((run / "timings.json").read_text())
        cause = f"ExportError: the ONNX graph differs from the JAX policy by {diff} on 512 observations; expected at most 1e-05"
        (run / "timings.json").write_text(json.dumps({**timings, "failed_steps": {"export": cause}}))
    other = _run_folder(tmp_path, "a5", seed=5, mjx=1.0, engine=None, seconds=120, epoch=62)
    timings = json.loads((other / "timings.json").read_text())
    (other / "timings.json").write_text(json.dumps({**timings, "failed_steps": {"export": "OSError: [Errno 28] No space left on device"}}))
    row = next(line for line in sweep.format_table(sweep.summarize(sweep.find_runs([tmp_path]))).splitlines()
               if line.startswith("| gait horse_walk vian |"))
    notes = row.rstrip(" |").rsplit("|", 1)[-1].strip()
    assert notes == ("seed 0, seed 1, seed 2, seed 3, seed 4: export failed (ExportError: the ONNX graph differs from the"
                     " JAX policy by 0.00655 on 512 observations; expected at most 1e-05) (shown for seed 0; the others"
                     " alike); no C-engine evaluation; seed 5: export failed (OSError: [Errno 28] No space left on device);"
                     " no C-engine evaluation"), notes


def test_the_table_shows_each_seed_and_the_versions_that_differ_between_rows(tmp_path):
    for name, seed, lr, jax_version in (("a0", 0, 1e-3, "0.10.2"), ("a1", 1, 1e-3, "0.10.2"), ("b0", 0, 3e-4, "0.11.2")):
        run = _run_folder(tmp_path, name, seed=seed, lr=lr, mjx=0.9 + 0.05 * seed, engine=1.0, seconds=100, epoch=62)
        timings = json.loads((run / "timings.json").read_text())
        timings["versions"] = {"python": "3.11.7", "jax": jax_version, "mujoco": "4.2.0"}
        (run / "timings.json").write_text(json.dumps(timings))
    table = sweep.format_table(sweep.summarize(sweep.find_runs([tmp_path])))
    assert "| per seed (MJX/C engine) |" in table and "| versions |" in table
    a = next(line for line in table.splitlines() if "learning_rate=0.001" in line)
    assert "| 0: 0.90/1.00, 1: 0.95/1.00 |" in a and a.endswith("| jax 0.10.2 |"), a
    b = next(line for line in table.splitlines() if "learning_rate=0.0003" in line)
    assert b.endswith("| jax 0.11.2 |"), b
    assert "Versions of every run: mujoco 4.2.0, python 3.11.7." in table
    # one version everywhere: no versions column
    for run in (tmp_path / "a0", tmp_path / "a1"):
        assert "| versions |" not in sweep.format_table(sweep.summarize([run]))


def _check(path: str) -> str:
    from vian_jax.config import check_run_dir

    try:
        check_run_dir(path)
        return ""
    except ValueError as e:
        return str(e)


def test_runs_started_together_under_one_new_folder_all_pass_the_run_dir_check(tmp_path):
    """A sweep starts its jobs at once, each checking that its run_dir can be made (made, then removed
    again) under the same new parent: measured on a GPU machine, 3 of 5 jobs failed 7 s in with
    "cannot make this folder (File exists: .../runs)" or "(No such file or directory: ...)"."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(8) as pool:
        for round_ in range(15):
            parent = tmp_path / f"sweep{round_}" / "runs"
            errors = [e for e in pool.map(_check, [str(parent / f"job{i}") for i in range(8)]) if e]
            assert errors == [], errors  # (an empty parent may stay where two checks overlapped)
    assert _check(str(tmp_path / "alone" / "runs" / "job")) == "" and not (tmp_path / "alone").exists()


@pytest.mark.slow
def test_a_run_with_no_trained_policy_skips_its_c_engine_evaluation(tmp_path, monkeypatch):
    """variant=x11 plays its reference open loop and writes no policy: with c_engine the job ends done,
    its C-engine evaluation skipped with the reason, not run and failed for want of a policy.onnx."""
    job = sweep.Job(overrides=["gait=horse", "variant=x11", "preset=smoke"], run_dir=tmp_path / "x11",
                    log=tmp_path / "logs" / "x11.log")
    lines = []
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    sweep.run_jobs([job], c_engine=True, echo=lines.append)
    assert job.returncode == 0, job.log.read_text()[-3000:]
    assert job.c_engine_returncode is None and "no trained policy" in job.c_engine_skipped
    assert (job.run_dir / "eval.json").is_file() and not (job.run_dir / "eval_engine-mujoco.json").exists()
    assert "engine=mujoco" not in job.log.read_text() and lines[-1].startswith("[vian_jax] sweep: done ")
def _job(root: Path, name: str, returncode: int | None, log: str = "", failed: str | None = None) -> sweep.Job:
    job = sweep.Job(overrides=[f"seed={name}"], run_dir=root / name, log=root / "logs" / f"{name}.log", returncode=returncode)
    job.log.parent.mkdir(parents=True, exist_ok=True)
    job.log.write_text(log)
    if failed is not None:
        job.run_dir.mkdir(parents=True)
        (job.run_dir / "FAILED").write_text(failed)
    return job


def test_the_table_names_each_job_that_did_not_finish_with_its_one_line_cause(tmp_path):
    done = _run_folder(tmp_path, "0", seed=0, mjx=0.9, engine=None, seconds=100, epoch=62)
    jobs = [
        sweep.Job(overrides=["seed=0"], run_dir=done, log=tmp_path / "logs" / "0.log", returncode=0),
        _job(tmp_path, "1", 2, failed="2026-12-24T10:00:00: TrainingDivergedError: training produced non-finite parameters\n",
             log="[vian_jax] error: training produced non-finite parameters; the run folder is kept\n"),
        _job(tmp_path, "2", 2, log="python -m vian_jax.train seed=2\n[vian_jax] error: clip=x.csv: no such file\n"),
        _job(tmp_path, "3", 1, log="Traceback (most recent call last):\n  File \"x.py\", line 1\nMemoryError: out of memory\n\n"),
        _job(tmp_path, "4", -9, log="[vian_jax] epoch   3 ...\n"),
        _job(tmp_path, "5", 130, log="[vian_jax] interrupted: stopped after epoch 3 (checkpoint at env step 3072);"
                                     " the run folder R is kept; continue with resume=R\n"),
        _job(tmp_path, "6", None),
    ]
    lines = sweep.not_finished(jobs)
    assert lines == [
        f"seed=1: failed: TrainingDivergedError: training produced non-finite parameters (FAILED; log {jobs[1].log})",
        f"seed=2: failed: clip=x.csv: no such file (log {jobs[2].log})",
        f"seed=3: failed: MemoryError: out of memory (log {jobs[3].log})",
        f"seed=4: killed by SIGKILL (log {jobs[4].log})",
        f"seed=5: stopped: stopped after epoch 3 (checkpoint at env step 3072); the run folder R is kept;"
        f" continue with resume=R (log {jobs[5].log})",
        "seed=6: not started",
    ], lines
    sweep.write_table([done], tmp_path / "table.md", not_finished=lines)
    table = (tmp_path / "table.md").read_text()
    assert "| gait horse_walk vian | 0 |" in table
    assert "Not finished (6 of the sweep's runs):\n" in table and all(f"- {line}\n" in table for line in lines), table
    assert json.loads((tmp_path / "table.json").read_text())["not_finished"] == lines


#: A sweep of two tiny trainings at once, too long to finish before it is stopped (no selection, no video);
#: SHORT_EPOCHS of 256 env steps, LONG_EPOCHS of 25600 (about a minute each on 2 CPU cores)
STOPPABLE = ["gait=horse", "preset=smoke", "select.every=0", "eval.num_trials=2", "seed=0,1", "hydra.launcher.par=2"]
SHORT_EPOCHS = ["ppo.num_epochs=200", "ppo.num_timesteps=51200"]
LONG_EPOCHS = ["ppo.num_epochs=20", "ppo.num_timesteps=512000"]


def _sweep_signalled(sweep_dir: Path, epochs: list[str], marker: str,
                     *signals: tuple[int, bool]) -> tuple[subprocess.CompletedProcess, list[int]]:
    """Starts the STOPPABLE sweep with `epochs` in its own process group, waits until both trainings'
    logs show `marker`, then sends each (signal, to the whole group?) in turn, 2 s apart; returns the
    finished command and the trainings' process ids (from their run folders' locks)."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "vian_jax.train", "-m", *STOPPABLE, *epochs, f"hydra.sweep.dir={sweep_dir}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 600
        while not (len(logs := sorted((sweep_dir / "logs").glob("*.log"))) == 2
                   and all(marker in log.read_text() for log in logs)):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.5)
        pids = [json.loads((sweep_dir / log.stem / "LOCK").read_text())["pid"] for log in logs]
        for sig, group in signals:
            (os.killpg if group else os.kill)(proc.pid, sig)
            time.sleep(2)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), pids


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.slow
def test_ctrl_c_to_a_sweep_stops_each_training_after_its_epoch_then_writes_the_table(tmp_path):
    sweep_dir = tmp_path / "sweep"
    # Ctrl-C: the terminal signals the whole group
    proc, pids = _sweep_signalled(sweep_dir, SHORT_EPOCHS, "epoch   2 ", (signal.SIGINT, True))
    assert proc.returncode == 130, (proc.stdout[-3000:], proc.stderr[-3000:])
    assert all(_gone(pid) for pid in pids), pids
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr, proc.stderr[-3000:]
    assert "[vian_jax] sweep: Ctrl-C: stopping the 2 running trainings after their epoch" in proc.stdout, proc.stdout
    err = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("[vian_jax] interrupted: sweep stopped by Ctrl-C: 0 of 2 runs finished,"
                                               " 2 stopped"), proc.stderr
    for path in sorted((sweep_dir / "logs").glob("*.log")):
        log = path.read_text()
        assert log.count("Ctrl-C: stopping after this epoch") == 1, log[-3000:]  # one SIGINT each, not two
        assert "[vian_jax] interrupted: stopped after epoch" in log and "Exception ignored" not in log, log[-3000:]
        run = sweep_dir / path.stem
        assert (run / "checkpoints").is_dir() and not (run / "LOCK").exists()
    table = (sweep_dir / "table.md").read_text()
    assert "Not finished (2 of the sweep's runs):" in table and "seed=0: stopped: stopped after epoch" in table, table


@pytest.mark.slow
def test_sigterm_to_a_sweep_stops_its_trainings_and_a_second_kills_them_at_once(tmp_path):
    sweep_dir = tmp_path / "sweep"
    proc, pids = _sweep_signalled(sweep_dir, LONG_EPOCHS, "compiled the training epoch",
                                  (signal.SIGTERM, False), (signal.SIGTERM, False))
    assert proc.returncode == 128 + signal.SIGTERM, (proc.stdout[-3000:], proc.stderr[-3000:])
    assert all(_gone(pid) for pid in pids), pids
    assert "[vian_jax] sweep: SIGTERM: stopping the 2 running trainings after their epoch" in proc.stdout, proc.stdout
    assert "[vian_jax] sweep: SIGTERM again: killing the 2 running trainings" in proc.stdout, proc.stdout
    assert "[vian_jax] interrupted: sweep stopped by SIGTERM: 0 of 2 runs finished" in proc.stderr, proc.stderr
    assert "seed=0: killed by SIGKILL" in (sweep_dir / "table.md").read_text()
