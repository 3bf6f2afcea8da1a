"""Run folders: one writer, clean failures, checkpoints that fall back, Ctrl-C, resume overrides.

Three tiny trainings serve every end-to-end test: one stopped with SIGINT (Ctrl-C; module fixture
`interrupted`), one killed with SIGKILL and then resumed with its newest checkpoint cut in half and
a safe override (`resumed`). The other CLI tests are refused before anything compiles.
"""

import json
import multiprocessing
import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vian_jax import config as config_lib
from vian_jax.learn import rundir

#: the smoke preset, 4 epochs; 2 evaluation trials, which the resume test changes to the preset's 4 trials of 2 s:
#: the shared smoke run's evaluation (tests/smoke_run.py), whose compiled programs the resumed run then loads
TINY = ["gait=horse", "preset=smoke", "ppo.num_epochs=4", "ppo.num_timesteps=4096", "video=false", "eval.num_trials=2"]
ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}


def _cli(module: str, *args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout, env=ENV)


def _one_line_error(proc: subprocess.CompletedProcess, *expected: str) -> str:
    """The one `[vian_jax] error:` line of a failed command, checked: exit code 2, no traceback, `expected` in it."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = [line for line in proc.stderr.splitlines() if line.startswith("[vian_jax] error:")]
    assert len(lines) == 1, proc.stderr[-3000:]
    for text in expected:
        assert text in lines[0], (text, lines[0])
    return lines[0]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _write_lock(run_dir: Path, pid: int, host: str | None = None) -> dict:
    record = {"pid": pid, "host": host or socket.gethostname(), "started": "2026-12-15T10:00:00", "command": "test holder"}
    (run_dir / rundir.LOCK).write_text(json.dumps(record))
    return record


def _rows(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _cut_in_half(step_dir: Path) -> Path:
    """Truncates the largest data file of an orbax checkpoint to half its size; returns it."""
    data = max((p for p in step_dir.rglob("*") if p.is_file() and p.parent.name == "d"), key=lambda p: p.stat().st_size)
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    return data


def _train_until(run_dir: Path, marker: str, sig: int, *extra: str) -> subprocess.CompletedProcess:
    """A tiny training in `run_dir` (overrides `extra` added), sent `sig` once a line with `marker` is printed."""
    proc = subprocess.Popen([sys.executable, "-m", "vian_jax.train", *TINY, *extra, f"run_dir={run_dir}"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if marker in line:
            proc.send_signal(sig)
            break
    out, err = proc.communicate(timeout=900)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "".join(seen) + out, err)


def _state(run_dir: Path) -> dict:
    return {"steps": rundir.checkpoint_steps(run_dir), "epochs": [r["epoch"] for r in _rows(run_dir)],
            "lock": rundir.read_lock(run_dir / rundir.LOCK), "policy": (run_dir / "policy").exists()}


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess, dict]:
    """A tiny run sent SIGINT (Ctrl-C) once epoch 2 is reported, and the folder's state right after. It
    compiles its evaluation in a thread during the epochs, as on a GPU (eval.precompile's default there),
    so on 2 CPU cores the stop comes while that thread is still inside XLA's compiler (the run waits for
    it, and says so in one line)."""
    run_dir = tmp_path_factory.mktemp("runs") / "interrupted"
    proc = _train_until(run_dir, "epoch   2", signal.SIGINT, "eval.precompile=true")
    return run_dir, proc, _state(run_dir)


@pytest.mark.slow
def test_ctrl_c_stops_after_the_epoch_with_one_line_and_a_resumable_folder(interrupted):
    run_dir, proc, state = interrupted
    assert proc.returncode == 130, (proc.stdout[-2000:], proc.stderr[-3000:])  # (a C++ abort would be -6)
    assert "Traceback" not in proc.stderr and "KeyboardInterrupt" not in proc.stderr, proc.stderr[-3000:]
    assert "terminate called" not in proc.stderr, proc.stderr[-3000:]
    lines = [line for line in proc.stderr.splitlines() if line.startswith("[vian_jax] interrupted")]
    assert len(lines) == 1 and f"resume={run_dir}" in lines[0], proc.stderr[-3000:]
    assert "Ctrl-C: stopping after this epoch" in proc.stdout
    assert state["lock"] is None and not state["policy"]  # lock released; stopped before the end of training
    assert len(state["steps"]) >= 2 and state["steps"][-1] < 4096, state
    assert state["epochs"] == list(range(1, len(state["steps"]) + 1)), state  # one row per checkpointed epoch


@pytest.fixture(scope="module")
def resumed(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess, dict]:
    """A tiny run killed (SIGKILL) once epoch 2 is reported, then resumed with its newest checkpoint cut in
    half and eval.num_trials=4."""
    run_dir = tmp_path_factory.mktemp("runs") / "killed"
    killed = _train_until(run_dir, "epoch   2", signal.SIGKILL)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    before = _state(run_dir)
    newest = run_dir / "checkpoints" / str(before["steps"][-1])
    cut = _cut_in_half(newest)
    size = cut.stat().st_size
    proc = _cli("vian_jax.train", f"resume={run_dir}", "eval.num_trials=4")
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    return run_dir, proc, {"newest": newest, "cut": cut.relative_to(newest), "size": size, "before": before}


@pytest.mark.slow
def test_resume_skips_a_corrupt_newest_checkpoint_keeps_it_and_falls_back(resumed):
    run_dir, proc, info = resumed
    newest, before = info["newest"], info["before"]
    moved = run_dir / "checkpoints_skipped" / newest.name
    line = next(line for line in proc.stdout.splitlines() if "skipped" in line)
    assert f"checkpoint {newest} skipped: {newest / info['cut']}: {info['size']} bytes, " in line, line
    assert "when saved (cut short or changed)" in line, line
    assert f"moved to {moved}" in line, line
    assert (moved / info["cut"]).stat().st_size == info["size"]  # kept as it was, not deleted
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    resumed_from = before["steps"][-2] // 1024  # the previous checkpoint's epoch (1024 env steps each)
    assert f"epoch {resumed_from + 1:>3}" in proc.stdout and f"epoch {resumed_from:>3} " not in proc.stdout
    assert rundir.checkpoint_steps(run_dir)[-1] == 4096


@pytest.mark.slow
def test_a_killed_run_leaves_a_stale_lock_that_resume_takes_over(resumed):
    run_dir, proc, info = resumed
    holder = info["before"]["lock"]
    assert holder is not None and holder["command"].startswith("python -m vian_jax.train") and "run_dir=" in holder["command"]
    assert f"stale lock of pid {holder['pid']} on {holder['host']}" in proc.stdout and "taking the lock over" in proc.stdout
    assert not (run_dir / rundir.LOCK).exists()


@pytest.mark.slow
def test_resume_never_lists_an_epoch_twice(resumed):
    run_dir, proc, info = resumed
    before = info["before"]
    newest_epoch = before["steps"][-1] // 1024
    assert before["epochs"] == list(range(1, len(before["epochs"]) + 1)) and len(before["epochs"]) <= newest_epoch, before
    if newest_epoch in before["epochs"]:  # (the kill may come before its row is written) the corrupt checkpoint's row
        assert f"metrics.jsonl: dropped 1 rows of epoch {newest_epoch} on" in proc.stdout
    assert [r["epoch"] for r in _rows(run_dir)] == [1, 2, 3, 4]


@pytest.mark.slow
def test_resume_applies_a_safe_override(resumed):
    run_dir, proc, _ = resumed
    assert "resume with eval.num_trials: 2 -> 4" in proc.stdout
    assert config_lib.from_yaml(run_dir / "config.yaml").eval["num_trials"] == 4  # the recorded fields, as stored
    assert json.loads((run_dir / "eval.json").read_text())["num_trials"] == 4


@pytest.mark.slow
def test_resume_refuses_unsafe_overrides_by_name(resumed):
    run_dir, _, _ = resumed
    before = (run_dir / "config.yaml").read_text()
    proc = _cli("vian_jax.train", f"resume={run_dir}", "seed=3", "gait=dog", "ppo.num_envs=32", "env.sim_dt=0.004",
                "eval.seed=5")
    line = _one_line_error(proc, "seed, gait, ppo.num_envs, env.sim_dt cannot change on resume", "eval.*")
    assert "eval.seed" not in line.split("cannot")[0]
    assert (run_dir / "config.yaml").read_text() == before and not (run_dir / rundir.LOCK).exists()


@pytest.mark.slow
def test_a_live_lock_refuses_train_and_resume(resumed, tmp_path):
    run_dir, _, _ = resumed
    _write_lock(run_dir, os.getpid())
    try:
        before = sorted(p.name for p in run_dir.iterdir())
        _one_line_error(_cli("vian_jax.train", f"resume={run_dir}"), f"{run_dir / 'LOCK'}: the run folder is in use by pid {os.getpid()}",
                        "test holder")
        fresh = tmp_path / "fresh"
        fresh.mkdir()
        _write_lock(fresh, os.getpid())
        _one_line_error(_cli("vian_jax.train", *TINY, f"run_dir={fresh}"), f"in use by pid {os.getpid()}")
        assert sorted(p.name for p in run_dir.iterdir()) == before and [p.name for p in fresh.iterdir()] == ["LOCK"]
    finally:
        (run_dir / rundir.LOCK).unlink()


@pytest.mark.slow
@pytest.mark.parametrize("bad", ["fps=-30", "ppo.num_timesteps=-100", "ppo.num_envs=0", "ppo.num_envs=-5"])
def test_bad_numbers_are_one_line_and_leave_no_folder(tmp_path, bad):
    run_dir = tmp_path / "bad"
    proc = _cli("vian_jax.train", "preset=smoke", bad, f"run_dir={run_dir}", timeout=300)
    _one_line_error(proc, f"{bad.split('=')[0]}=", "expected")
    assert not run_dir.exists()


@pytest.mark.slow
def test_a_start_that_fails_after_the_folder_is_made_removes_it(tmp_path):
    clip = tmp_path / "broken.csv"
    clip.write_text("scorer,DLC\nbodyparts,nose\n1,2,3\n")
    run_dir = tmp_path / "run"
    proc = _cli("vian_jax.train", "preset=smoke", f"clip={clip}", f"run_dir={run_dir}", timeout=300)
    _one_line_error(proc, "nothing was trained yet", f"removed the run folder {run_dir}")
    assert not run_dir.exists()


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["deleted", "truncated"])
def test_evaluate_without_a_readable_policy_is_one_line(resumed, tmp_path, damage):
    src, _, _ = resumed
    run_dir = tmp_path / "run"
    shutil.copytree(src, run_dir)
    params = run_dir / "policy" / "params.msgpack"
    if damage == "deleted":
        shutil.rmtree(run_dir / "policy")
    else:
        params.write_bytes(params.read_bytes()[: params.stat().st_size // 2])
    proc = _cli("vian_jax.evaluate", str(run_dir), timeout=300)
    _one_line_error(proc, str(params))


# In-process: the lock, the folder after a failure, checkpoint fallback (no training).


def _try_lock(run_dir: str, start, done, queue) -> None:
    start.wait()  # all at once
    try:
        rundir.acquire(Path(run_dir), "racer")
        queue.put("won")
    except rundir.RunFolderError:
        queue.put("refused")
    done.wait(60)  # the winner stays alive (its lock not stale) until every racer has tried


def test_of_concurrent_starts_exactly_one_takes_the_lock(tmp_path):
    ctx = multiprocessing.get_context("fork")
    queue, start, done = ctx.Queue(), ctx.Barrier(6), ctx.Event()
    procs = [ctx.Process(target=_try_lock, args=(str(tmp_path), start, done, queue)) for _ in range(6)]
    for p in procs:
        p.start()
    results = sorted(queue.get(timeout=60) for _ in procs)
    holder = rundir.read_lock(tmp_path / rundir.LOCK)
    done.set()
    for p in procs:
        p.join(60)
    assert results == ["refused"] * 5 + ["won"], results
    assert holder["command"] == "racer" and holder["pid"] in {p.pid for p in procs}


def test_stale_and_foreign_locks(tmp_path, capsys):
    _write_lock(tmp_path, _dead_pid())
    record = rundir.acquire(tmp_path, "me")
    assert "that process is gone; taking the lock over" in capsys.readouterr().out
    assert rundir.read_lock(tmp_path / rundir.LOCK) == record
    rundir.release(tmp_path, record)
    assert not (tmp_path / rundir.LOCK).exists()
    _write_lock(tmp_path, os.getpid(), host="another-host")
    with pytest.raises(rundir.RunFolderError, match="in use by pid .* on another-host .*delete .*LOCK once that run"):
        rundir.acquire(tmp_path, "me")


def test_a_pid_reused_by_another_process_is_a_stale_lock(tmp_path):
    record = _write_lock(tmp_path, os.getpid())
    assert rundir._alive(record)
    record["proc_start"] = "1"  # this pid, but a process that started at another time
    (tmp_path / rundir.LOCK).write_text(json.dumps(record))
    rundir.acquire(tmp_path, "me")


def test_a_failure_after_a_checkpoint_marks_the_folder_and_resume_reports_it(tmp_path, capsys):
    run_dir = tmp_path / "run"
    with pytest.raises(RuntimeError) as err:
        with rundir.RunFolder(run_dir, new=True, command="test"):
            (run_dir / "checkpoints" / "1024").mkdir(parents=True)
            raise RuntimeError("the evaluation broke")
    assert "FAILED records the error" in err.value.__notes__[0]
    assert "RuntimeError: the evaluation broke" in (run_dir / rundir.FAILED).read_text()
    with rundir.RunFolder(run_dir, new=False, command="test"):
        pass
    out = capsys.readouterr().out
    assert "the previous start of this run failed" in out and "the evaluation broke" in out
    assert not (run_dir / rundir.FAILED).exists() and not (run_dir / rundir.LOCK).exists()


def test_resume_override_split():
    safe, refused = rundir.split_resume_overrides(
        ["resume=/r", "eval.seed=1", "video=false", "ppo.num_timesteps=1e6", "++env.sim_dt=0.004", "seed=2", "gait=dog",
         "ppo.num_envs=8", "evaluation=1"])
    assert safe == ["eval.seed=1", "video=false", "ppo.num_timesteps=1e6"]
    assert refused == ["++env.sim_dt=0.004", "seed=2", "gait=dog", "ppo.num_envs=8", "evaluation=1"]


@pytest.mark.parametrize("damage", ["data cut in half", "empty _METADATA"])
def test_checkpointer_falls_back_past_a_damaged_newest_checkpoint(tmp_path, damage):
    from vian_jax.learn.ppo import Checkpointer

    ck = Checkpointer(tmp_path / "checkpoints")
    template = {"w": np.zeros((64, 64), np.float32), "epoch": np.int64(0)}
    for step in (1, 2, 3):
        ck.save(step, {"w": np.full((64, 64), step, np.float32), "epoch": np.int64(step)})
    newest = tmp_path / "checkpoints" / "3"
    if damage == "data cut in half":
        for p in (newest / "default" / "d").iterdir():
            p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
        bad = "default/d/"
    else:
        (newest / "default" / "_METADATA").write_text("")
        bad = "default/_METADATA: 0 bytes, "
    lines = []
    step, payload = Checkpointer(tmp_path / "checkpoints").restore_latest(template, log=lines.append)
    assert step == 2 and int(payload["epoch"]) == 2 and float(payload["w"][0, 0]) == 2.0
    moved = tmp_path / "checkpoints_skipped" / "3"
    assert len(lines) == 1 and f"checkpoint {newest} skipped: {newest}/{bad}" in lines[0] and f"moved to {moved}" in lines[0]
    assert moved.is_dir() and not newest.exists()
    again = Checkpointer(tmp_path / "checkpoints")
    again.save(4, {"w": np.full((64, 64), 4, np.float32), "epoch": np.int64(4)})  # a later save neither stops nor deletes it
    assert again.manager.all_steps() == [1, 2, 4] and moved.is_dir()


def test_a_save_cut_short_leaves_the_earlier_checkpoints_usable(tmp_path):
    """What a process killed during a checkpoint write leaves: orbax's unfinished temporary folder."""
    from vian_jax.learn.ppo import Checkpointer

    ck = Checkpointer(tmp_path / "checkpoints")
    for step in (1, 2):
        ck.save(step, {"w": np.full((8,), step, np.float32)})
    partial = tmp_path / "checkpoints" / "3.orbax-checkpoint-tmp-1797369083889353567"
    shutil.copytree(tmp_path / "checkpoints" / "2", partial)
    (partial / "default" / "_METADATA").write_text("{")
    again = Checkpointer(tmp_path / "checkpoints")
    step, payload = again.restore_latest({"w": np.zeros((8,), np.float32)})
    assert step == 2 and float(payload["w"][0]) == 2.0
    again.save(3, {"w": np.full((8,), 3, np.float32)})
    assert Checkpointer(tmp_path / "checkpoints").restore_latest({"w": np.zeros((8,), np.float32)})[0] == 3


def test_checkpointer_moves_nothing_when_no_checkpoint_restores(tmp_path):
    from vian_jax.learn.ppo import Checkpointer, CheckpointError

    ck = Checkpointer(tmp_path / "checkpoints")
    ck.save(1, {"w": np.ones((8,), np.float32)})
    (tmp_path / "checkpoints" / "1" / "default" / "_METADATA").write_text("")
    with pytest.raises(CheckpointError, match="no checkpoint in .* restores: step 1: .*_METADATA: 0 bytes, .* when saved"):
        Checkpointer(tmp_path / "checkpoints").restore_latest({"w": np.zeros((8,), np.float32)})
    assert (tmp_path / "checkpoints" / "1").is_dir() and not (tmp_path / "checkpoints_skipped").exists()


def test_resume_extends_num_timesteps_in_whole_epochs_and_keeps_the_rest(tmp_path):
    from vian_jax.learn import runs, train

    stored = config_lib.compose(["gait=horse", "preset=smoke", f"run_dir={tmp_path}"])  # epochs of 1024 env steps
    (tmp_path / "config.yaml").write_text(config_lib.to_yaml(config_lib.replace(stored, env=runs.resolved_env(stored))))
    (tmp_path / "checkpoints" / "2048").mkdir(parents=True)
    defaults = config_lib.TrainConfig()  # what the command line composes (the default preset), overrides applied
    given = config_lib.replace(defaults, resume=str(tmp_path), ppo=config_lib.replace(defaults.ppo, num_timesteps=5000),
                               eval={"seed": 7})
    config_lib.validate(given, check_paths=True)  # 5000 steps of the default batch would not do; the stored one's do
    cfg, run_dir, changes = train._prepare_run_dir(given, ["ppo.num_timesteps=5000", "eval.seed=7"])
    assert run_dir == tmp_path and (cfg.ppo.num_timesteps, cfg.ppo.num_epochs) == (5120, 5)
    assert cfg.ppo.num_envs == stored.ppo.num_envs == 16 and cfg.eval.seed == 7  # not the composed default 8192
    assert changes == ["ppo.num_timesteps: 2048 -> 5120", "ppo.num_epochs: 2 -> 5", "eval.seed: 1234 -> 7"]
    short = config_lib.replace(given, ppo=config_lib.replace(defaults.ppo, num_timesteps=1000))
    with pytest.raises(ValueError, match="ppo.num_timesteps=1000: the newest checkpoint .* already holds 2048 steps"):
        train._prepare_run_dir(short, ["ppo.num_timesteps=1000"])
