"""`python -m vian_jax.train gait=horse`: clip -> reference -> Brax PPO -> evaluated, exported policy.

Hydra override syntax: `gait=dog`, `clip=path/to/file.csv mapping=superanimal_quadruped`,
`variant=rl|rl_folded|x11`, `reference.index=time`, `task=backflip`, `preset=smoke`, `ppo.num_timesteps=2e7`, sweeps with
`-m gait=horse,dog seed=0,1,2`, and `resume=RUN_DIR` to continue a stopped run.

A run folder holds: config.yaml (the resolved configuration), reference.npz and its figures,
tb/ (TensorBoard), metrics.jsonl, checkpoints/ (orbax, optimizer state included), policy/ (final
parameters), policy_export.npz + policy_export.json (NumPy-only policy for the robot), policy.onnx +
policy_deploy.json (the deployed controller's file set, vian_jax.sim.deploy), eval.json,
training.png and rollout.mp4.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import jax
import numpy as np

from vian_jax import config as config_lib
from vian_jax.learn import rundir, runs, timing
from vian_jax.learn.runs import build_reference, make_env, make_randomization_fn, prepare, use_compilation_cache
from vian_jax._compat import ensure_brax_compat
from vian_jax.config import TrainConfig
from vian_jax.learn.timing import PhaseTimes


def _fmt_time(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f}s"
    m, s = divmod(int(round(seconds)), 60)
    if m < 60:
        return f"{m}m{s:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m"


def _fmt_num(x: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.2f}{unit}"
    return f"{x:.0f}"


class RunLogger:
    """Terminal progress, TensorBoard scalars and metrics.jsonl for one run."""

    def __init__(self, run_dir: Path, total_steps: int):
        from tensorboardX import SummaryWriter

        import logging

        logging.getLogger("absl").setLevel(logging.WARNING)  # orbax's per-save INFO lines
        self.run_dir = run_dir
        self.total_steps = total_steps
        self.writer = SummaryWriter(str(run_dir / "tb"))
        self.jsonl = None  # opened at the first epoch (see _open_metrics)
        self.t_start = time.perf_counter()

    def _open_metrics(self, first_epoch: int):
        """metrics.jsonl for appending, without the rows of epochs >= `first_epoch`: a resumed run trains
        those again from its checkpoint, so no epoch is ever listed twice (unreadable lines, such as a
        last line cut by a killed process, are dropped too). Says what it dropped."""
        path = self.run_dir / "metrics.jsonl"
        if path.exists():
            lines = path.read_text().splitlines()
            keep = [line for line in lines if (_row_epoch(line) or first_epoch) < first_epoch]
            if len(keep) < len(lines):
                rundir.write_text_atomic(path, "".join(line + "\n" for line in keep))
                print(f"[vian_jax] {path}: dropped {len(lines) - len(keep)} rows of epoch {first_epoch} on (trained"
                      " again from the checkpoint)", flush=True)
        return open(path, "a")

    def compiled(self, seconds: float) -> None:
        print(f"[vian_jax] compiled the training epoch in {seconds:.1f} s", flush=True)
        self.writer.add_scalar("time/compile_s", seconds, 0)

    def epoch(self, report) -> None:
        m = report.metrics
        reward = m.get("episode/sum_reward", float("nan"))
        pct = 100.0 * report.env_steps / max(report.total_env_steps, 1)
        print(
            f"[vian_jax] epoch {report.epoch:>3}  steps {_fmt_num(report.env_steps)}/{_fmt_num(report.total_env_steps)}"
            f" ({pct:4.1f}%)  {_fmt_num(report.steps_per_second)} steps/s  episode reward {reward:8.2f}"
            f"  len {m.get('episode/length', float('nan')):6.1f}  reward/step {m.get('rollout/reward_per_step', float('nan')):6.3f}"
            f"  training ETA {'<1s' if 0 < report.eta_seconds < 1 else _fmt_time(report.eta_seconds)}",
            flush=True,
        )
        for k, v in m.items():
            if math.isfinite(v):
                self.writer.add_scalar(k, v, report.env_steps)
        self.writer.add_scalar("training/sps", report.steps_per_second, report.env_steps)
        self.writer.flush()
        if self.jsonl is None:
            self.jsonl = self._open_metrics(report.epoch)
        row = {"epoch": report.epoch, "env_steps": report.env_steps, "seconds": report.seconds,
               "sps": report.steps_per_second, "wall": time.perf_counter() - self.t_start, **m}
        self.jsonl.write(json.dumps(row) + "\n")
        self.jsonl.flush()

    def close(self) -> None:
        self.writer.close()
        if self.jsonl is not None:
            self.jsonl.close()


def _row_epoch(line: str) -> int | None:
    """The epoch of one metrics.jsonl line, None when the line is not a readable row."""
    try:
        return int(json.loads(line)["epoch"])
    except (ValueError, KeyError, TypeError):
        return None


class _StopAtEpochEnd:
    """Ctrl-C while epochs run: the first lets the epoch finish and its checkpoint be written, then
    stops (KeyboardInterrupt from `check`); a second stops at once. Before `arm` (compiling) and
    after `disarm`, Ctrl-C stops at once as usual."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def arm(self) -> None:
        if self._previous is None and threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)

    def disarm(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt("stopped at a second Ctrl-C, during an epoch")
        self.requested = True
        print("[vian_jax] Ctrl-C: stopping after this epoch and its checkpoint (Ctrl-C again stops at once)", flush=True)

    def check(self, report) -> None:
        if self.requested:
            raise KeyboardInterrupt(f"stopped after epoch {report.epoch} (checkpoint at env step {report.env_steps})")


def _prepare_run_dir(cfg: TrainConfig, overrides: Sequence[str] = ()) -> tuple[TrainConfig, Path, list[str]]:
    """The run's configuration and folder, checked; nothing is written. Returns (cfg, run_dir, changes).

    A new run: `cfg` with its environment's full configuration (an unknown env field is a
    ValueError). `resume=`: the folder's config.yaml, with the fields named by `overrides` (the
    command line's `key=value`; their values come from `cfg`) taken from `cfg` where
    `rundir.SAFE_RESUME_KEYS` allows it; any other is refused by name. `changes` lists
    "key: stored -> new" for each changed field. `ppo.num_timesteps` extends (or shortens) the run in
    epochs of the stored size; it cannot go below the newest checkpoint's step.
    """
    from omegaconf import OmegaConf

    if not cfg.resume:
        run_dir = Path(cfg.run_dir or config_lib.default_run_dir(cfg))
        prepared = prepare(cfg)  # an unknown env or eval field is refused before the folder exists
        return config_lib.replace(prepared, run_dir=str(run_dir)), run_dir, []
    run_dir = Path(cfg.resume)
    stored_path = run_dir / "config.yaml"
    safe, refused = rundir.split_resume_overrides(overrides)
    if refused:
        raise rundir.RunFolderError(
            f"resume={run_dir}: {', '.join(rundir.override_key(o) for o in refused)} cannot change on resume (the"
            f" checkpoints were trained with the values in {stored_path}); resume may change"
            f" {', '.join(rundir.SAFE_RESUME_KEYS)}; start a new run to change the others"
        )
    runs.verify_files(run_dir, "config.yaml", note=True)  # (its errors name the file)
    try:
        stored = config_lib.from_yaml(stored_path)
    except ValueError as err:
        text = str(err)
        raise ValueError(text if text.startswith(str(stored_path)) else f"{stored_path}: {text}") from None
    given, node = OmegaConf.structured(cfg), OmegaConf.structured(stored)
    keys = [rundir.override_key(o) for o in safe]
    for key in keys:
        OmegaConf.update(node, key, OmegaConf.select(given, key), merge=False)
    if "ppo.num_timesteps" in keys:
        from vian_jax.learn.ppo import layout

        per_epoch = layout(stored.ppo, 1).env_steps_per_epoch
        epochs = max(1, math.ceil(cfg.ppo.num_timesteps / per_epoch))
        trained = max(rundir.checkpoint_steps(run_dir), default=0)
        if epochs * per_epoch < trained:
            raise ValueError(f"ppo.num_timesteps={cfg.ppo.num_timesteps}: the newest checkpoint in {run_dir / 'checkpoints'}"
                             f" already holds {trained} steps; expected at least that many")
        node.ppo.num_timesteps, node.ppo.num_epochs = epochs * per_epoch, epochs
    try:
        new = prepare(config_lib.to_object(node))
    except ValueError as err:
        raise ValueError(f"resume={run_dir}: {err}") from None
    old_flat, new_flat = (config_lib.flat(OmegaConf.structured(c)) for c in (prepare(stored), new))  # every field
    changes = [f"{k}: {old_flat.get(k)} -> {v}" for k, v in new_flat.items() if old_flat.get(k) != v]
    return config_lib.replace(new, resume=str(run_dir), run_dir=str(run_dir)), run_dir, changes



def run(cfg: TrainConfig, overrides: Sequence[str] = (), times: PhaseTimes | None = None) -> Path:
    """Runs the whole job for `cfg` and returns the run folder.

    The folder is locked for the run (`vian_jax.learn.rundir`); a failed start removes what it wrote or
    marks the folder FAILED. With `cfg.resume`, `overrides` (`key=value` strings or keys) name the
    fields of `cfg` to carry into the resumed run; only those of `rundir.SAFE_RESUME_KEYS` are accepted.
    `times` collects the wall time of each phase (`vian_jax.learn.timing`; the command line passes the
    phases before this call); the run prints them at its end and writes RUN_DIR/timings.json.
    """
    from vian_jax.learn import distributed

    times = times if times is not None else PhaseTimes()
    with times.phase("config"):
        ensure_brax_compat()
        config_lib.validate(cfg, check_paths=True)
        use_compilation_cache(cfg.compilation_cache)
        distributed.initialize(cfg.distributed)
        cfg, run_dir, changes = _prepare_run_dir(cfg, overrides)
    main_process = distributed.is_main_process()
    with rundir.RunFolder(run_dir, new=not cfg.resume, writer=main_process):
        if main_process and (changes or not cfg.resume):
            rundir.write_text_atomic(run_dir / "config.yaml", config_lib.to_yaml(cfg))
            runs.record_files(run_dir, "config.yaml", create=not cfg.resume)  # the run's manifest starts here
        if changes:
            print(f"[vian_jax] resume with {'; '.join(changes)} ({run_dir / 'config.yaml'} updated)", flush=True)
        return _run_in_folder(cfg, run_dir, times)


class _Later:
    """A job run in a thread from `start` on (once), while the main thread mostly waits for the device.
    `wait` joins it and returns its result; a failure is one stderr line (`_failure`) and the result
    `_default`: the run goes on without it."""

    _default = None
    _what = "a background job"  # for the line that says a stop waits for it
    _start_at_wait = True  # a job never started (training stopped before its first epoch) runs at the wait

    def __init__(self) -> None:
        self._job: tuple | None = None
        self._thread: threading.Thread | None = None
        self._result = self._default
        self._error: BaseException | None = None

    def add(self, *job) -> None:
        self._job = job

    def _run(self, *job):
        raise NotImplementedError

    def _failure(self, job, error: BaseException) -> str:
        raise NotImplementedError

    def start(self) -> None:
        if self._job is None or self._thread is not None:
            return

        def run(*job):
            try:
                self._result = self._run(*job)
            except Exception as err:  # noqa: BLE001 - reported by wait()
                self._error = err

        self._thread = threading.Thread(target=run, args=self._job, name=f"vian_jax-{type(self).__name__}", daemon=True)
        self._thread.start()

    def join(self) -> None:
        """Waits for a started job to end, keeping its result for `wait` (a process must not exit while
        the thread is inside JAX: Ctrl-C or an error during training would end it mid-compile)."""
        if self._thread is not None:
            if self._thread.is_alive():
                print(f"[vian_jax] waiting for {self._what} to finish before stopping", file=sys.stderr, flush=True)
            self._thread.join()

    def wait(self):
        if self._job is None:
            return self._default
        if self._thread is None and not self._start_at_wait:
            self._job = None
            return self._default
        self.start()
        self._thread.join()
        job, self._job = self._job, None
        if self._error is not None:
            print(f"[vian_jax] {self._failure(job, self._error)}", file=sys.stderr, flush=True)
            return self._default
        return self._result


class LaterFigures(_Later):
    """The reference's figures (`vian_jax.motion.plots.reference_figures`), drawn in a thread from
    `start` on, so that matplotlib's seconds (most of the reference phase: 6 PNGs, 4-8 s on 2 CPU
    cores) overlap the training epochs, while the main thread mostly waits for the device. It starts
    after the training epoch is compiled, not before: tracing holds Python's lock as drawing does,
    and the two would only take turns. `add(ref, details, out_dir)`; `wait` joins it, reports a
    failure in one line (the figures are not needed by the run: it goes on) and returns the paths
    written."""

    _default: list = []
    _what = "the reference's figures"

    def _run(self, ref, details, out_dir):
        from vian_jax.motion import plots

        return plots.reference_figures(ref, details, Path(out_dir))

    def _failure(self, job, error) -> str:
        return f"figures not written to {job[2]}: {type(error).__name__}: {error}"


class LaterEvaluation(_Later):
    """The evaluation's rollout compiled in a thread while the epochs run (`add(cfg, env, reference)`,
    the run's training env): its env is built and its programs compiled
    (`vian_jax.sim.rollout.precompile`) with the network's initial parameters; the trained ones run
    in them. `wait` returns that evaluation env (pass it to `evaluate.evaluate(eval_env=...)`), or
    None when it was never started or failed (one line; the evaluation then compiles as before)."""

    _what = "the evaluation's compilation"
    _start_at_wait = False  # no epochs to hide it: the evaluation compiles in the main thread as before

    def _run(self, cfg, env, reference):
        from vian_jax import tasks
        from vian_jax.learn import policy as policy_lib, runs
        from vian_jax.sim import rollout

        eval_env = runs.eval_env(cfg, reference, env=env)
        policy = policy_lib.make_jax_policy(policy_lib.template_params(eval_env, cfg), eval_env, cfg,
                                            deterministic=cfg.eval.deterministic)
        rollout.precompile(tasks.get(cfg.task).evaluate, eval_env, policy, cfg, None)
        return eval_env

    def _failure(self, job, error) -> str:
        return f"evaluation not compiled during training ({type(error).__name__}: {error}); it compiles now"


def _terrain_curriculum(cfg: TrainConfig, env):
    """The training's `ppo.TerrainCurriculum` where `cfg.curriculum` asks for one (None otherwise); a
    ValueError where the env has no randomized steps to grow."""
    from vian_jax.learn import ppo

    if not cfg.curriculum.enabled:
        return None
    rows = getattr(getattr(env, "config", None), "randomization", None)
    if not cfg.randomize or rows is None or not rows.on("terrain_steps"):
        raise ValueError("curriculum.enabled=true: the training env has no randomized terrain steps to grow; expected"
                         " env.scene=steps with the terrain_steps row on (the gaits' default) and randomize=true")
    return ppo.TerrainCurriculum(tuple(int(i) for i in env.step_geom_ids), cfg.curriculum.start, cfg.curriculum.until)


def _run_in_folder(cfg: TrainConfig, run_dir: Path, times: PhaseTimes) -> Path:
    """Reference, training, export, evaluation and video of a prepared (and locked) run folder."""
    from vian_jax.learn import distributed

    t0 = time.perf_counter()
    print(f"[vian_jax] run folder {run_dir}  (jax {jax.__version__}, {jax.device_count()} x {jax.devices()[0].device_kind})", flush=True)

    figures = LaterFigures()  # the reference's figures, drawn while the epochs run on the device
    later_eval = LaterEvaluation()  # the evaluation's programs, compiled while the epochs run
    reference = _folder_reference(cfg, run_dir, times, figures)
    with times.phase("env"):
        env = make_env(cfg, reference)
    result = selection = None  # variant x11 trains no policy: the X-11 reference is played open loop
    if cfg.variant == "x11":
        print("[vian_jax] variant=x11: the X-11 reference is played open loop; no training", flush=True)
    else:
        result, selection = _train_in_folder(cfg, run_dir, times, env, reference, figures, later_eval, t0)

    if not distributed.is_main_process():
        return run_dir
    figures.start()  # variant x11 trains nothing: drawn during its evaluation
    evaluated, results = _evaluate_in_folder(cfg, run_dir, times, env, reference, selection, later_eval, t0)
    # After the evaluated policy nothing turns the trained run into a failed one: a step that fails says
    # so in one line (its traceback in RUN_DIR/failed_<step>.txt), is recorded in timings.json, and the
    # run ends done.
    failed: dict[str, str] = {}
    if result is not None:  # the robot's file sets, after the evaluation: its figures come first
        _after_evaluation("export", run_dir, failed, lambda: _export_in_folder(cfg, run_dir, times, env, result))
    if cfg.video:
        from vian_jax.learn import video

        def render() -> None:
            with times.phase("video"):
                video.rollout_video(run_dir, cfg=cfg, env=env, reference=reference)

        _after_evaluation("video", run_dir, failed, render)
    with times.phase("figures"):
        figures.wait()  # (a failure there is already one line: LaterFigures)
    _after_evaluation("timings", run_dir, failed, lambda: _write_timings(run_dir, times, evaluated, failed))
    without = f" (without {', '.join(failed)}: see the lines above)" if failed else ""
    print(f"[vian_jax] done in {_fmt_time(time.perf_counter() - t0)}: {run_dir}; {verdict(results, cfg.eval.target)}{without}",
          flush=True)
    return run_dir


#: What writes each step's files again once the cause of its failure is fixed.
_REDO = {"export": "python -m vian_jax.export {run}", "video": "python -m vian_jax.video {run}"}


def _after_evaluation(step: str, run_dir: Path, failed: dict[str, str], job) -> None:
    """Runs `job` (a step after the evaluated policy); an exception is not raised but reported in one
    line (what failed, and the command that writes the step's files once fixed), its traceback written
    to RUN_DIR/failed_<step>.txt, and `failed[step]` set to the line. Ctrl-C still stops the run."""
    import traceback

    try:
        job()
    except Exception as err:  # noqa: BLE001 - the trained policy and eval.json are kept whatever failed here
        text = str(err).strip().splitlines()
        cause = f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")
        hint = None
        if isinstance(err, ImportError):  # a missing extra: its install line
            from vian_jax import cli

            hint = cli.install_hint(err) or None
        failed[step] = cause
        trace = run_dir / f"failed_{step}.txt"
        try:
            trace.write_text("".join(traceback.format_exception(err)))
            where = f"; traceback in {trace}"
        except OSError:
            where = ""
        redo = _REDO.get(step, "").format(run=run_dir)
        print(f"[vian_jax] {step} failed ({cause}){'; ' + hint if hint else ''}; the trained policy and eval.json are"
              f" kept{'; once fixed, ' + redo + ' writes its files' if redo else ''}{where}", flush=True)


def _folder_reference(cfg: TrainConfig, run_dir: Path, times: PhaseTimes, figures: LaterFigures):
    """The run's reference: RUN_DIR/reference.npz when there (a resumed run), else built from the clip
    (its figures handed to `figures`) and written whole before it is used."""
    from vian_jax.learn import distributed
    from vian_jax.motion.reference import save_reference

    ref_path = run_dir / "reference.npz"
    with times.phase("reference"):
        if ref_path.exists():
            return runs.load_reference(run_dir)  # checked against the run's manifest
        reference = build_reference(cfg, figures_dir=run_dir / "figures", draw=figures.add)
        partial = save_reference(reference, run_dir / ".reference.tmp.npz")
        partial.replace(ref_path)  # never a half-written reference.npz, even when interrupted
        if distributed.is_main_process():  # (the run folder's one writer)
            runs.record_files(run_dir, "reference.npz", clip=cfg)  # and the clip it was built from
    return reference


def _train_in_folder(cfg: TrainConfig, run_dir: Path, times: PhaseTimes, env, reference, figures: LaterFigures,
                     later_eval: LaterEvaluation, t0: float) -> tuple:
    """Trains the run's policy (`_train_policy`), the evaluation compiled in a thread meanwhile where
    `cfg.eval.precompile` (default: off the CPU); saves it in policy/ (with a selection also
    policy_last/ and selection.json) and draws training.png. Returns (the training result, the
    `vian_jax.learn.selection.Selection` or None)."""
    from vian_jax.learn import distributed, policy as policy_lib

    precompile = cfg.eval.precompile if cfg.eval.precompile is not None else jax.default_backend() != "cpu"
    if distributed.is_main_process() and precompile:
        later_eval.add(cfg, env, reference)
    result, selection = _train_policy(cfg, run_dir, times, env, reference, figures, later_eval)
    with times.phase("save"):
        policy_lib.save_params(run_dir / "policy", result.params, env)
        if distributed.is_main_process():
            runs.record_files(run_dir, *runs.POLICY_FILES)
        if selection is not None:
            policy_lib.save_params(run_dir / "policy_last", result.last_params, env)
            selection.record(run_dir, result.best, result.history[-1].epoch if result.history else result.best["epoch"])
    if selection is not None:
        kept = result.best
        print(f"[vian_jax] kept the policy of epoch {kept['epoch']} in policy/ ({cfg.select.metric} {kept['score']:.2f}"
              f" over {selection.num_trials} trials of select.seed={cfg.select.seed}; selection.json); the last epoch's"
              " is in policy_last/" if kept["score"] is not None else
              "[vian_jax] no epoch was evaluated: policy/ is the last epoch's", flush=True)
    with times.phase("plots"):
        from vian_jax.learn import training_plots

        training_plots.training_curves(run_dir / "metrics.jsonl", run_dir / "training.png")
    print(f"[vian_jax] trained {_fmt_num(result.env_steps)} steps in {_fmt_time(time.perf_counter() - t0)} (wall, compile included)", flush=True)
    return result, selection


def _selection(cfg: TrainConfig, env, reference, later_eval: LaterEvaluation):
    """Which epoch's policy is kept (`vian_jax.learn.selection.Selection`, evaluating in the precompiled
    env where there is one), on the main process with `select.every` > 0; else None (the other
    processes keep what process 0 keeps)."""
    from vian_jax.learn import distributed, ppo

    if not (distributed.is_main_process() and cfg.select.every > 0):
        return None
    from vian_jax.learn import runs as runs_lib, selection as selection_lib

    epochs = ppo.layout(cfg.ppo, jax.local_device_count(), jax.process_count()).num_epochs
    return selection_lib.Selection(cfg, epochs, lambda: later_eval.wait() or runs_lib.eval_env(cfg, reference, env=env))


def _train_policy(cfg: TrainConfig, run_dir: Path, times: PhaseTimes, env, reference, figures: LaterFigures,
                  later_eval: LaterEvaluation) -> tuple:
    """`ppo.train` on the run's env, resumable from RUN_DIR/checkpoints: each epoch logged (`RunLogger`),
    a stop signal honoured at an epoch's end (`_StopAtEpochEnd`) and the policy to keep chosen
    (`_selection`); the figures and the evaluation's compilation start once the epoch is compiled,
    and the figures are waited for when training ends (also when it fails). Adds the training's
    phases and that wait to `times`; returns (the result, the selection or None)."""
    from vian_jax.learn import ppo

    logger = RunLogger(run_dir, cfg.ppo.num_timesteps)
    stop = _StopAtEpochEnd()
    selection = _selection(cfg, env, reference, later_eval)

    def on_compile(seconds: float) -> None:
        logger.compiled(seconds)
        stop.arm()
        figures.start()
        later_eval.start()

    def on_epoch(report) -> None:
        stop.arm()  # (several processes compile on the first call: no on_compile)
        line = selection.report_line(report) if selection is not None else None
        if line:
            print(line, flush=True)
        logger.epoch(report)
        stop.check(report)

    try:
        result = ppo.train(
            env,
            cfg.ppo,
            seed=cfg.seed,
            randomization_fn=make_randomization_fn(env),
            checkpoint_dir=run_dir / "checkpoints",
            resume=bool(cfg.resume),
            on_epoch=on_epoch,
            on_compile=on_compile,
            select=selection,
            curriculum=_terrain_curriculum(cfg, env),
        )
    except BaseException:
        later_eval.join()  # never leave the process while that thread is inside JAX's compiler
        raise
    finally:
        stop.disarm()
        logger.close()
        waited = time.perf_counter()
        figures.wait()  # what the epochs did not hide; also when training failed (a bad clip shows there)
        waited = time.perf_counter() - waited
    for name in ("setup", "restore", "compile", "epochs", "select", "checkpoints"):
        if f"{name}_s" in result.timings:
            times.add(name, result.timings[f"{name}_s"])
    times.add("figures", waited)
    return result, selection


def _evaluate_in_folder(cfg: TrainConfig, run_dir: Path, times: PhaseTimes, env, reference, selection,
                        later_eval: LaterEvaluation, t0: float) -> tuple[float, dict]:
    """Evaluates the run's policy (eval.json; in the selection's env or the precompiled one where there
    is one) and prints its table; returns the run's time so far to the evaluated policy [s] and the results."""
    from vian_jax.learn import evaluate as eval_lib

    with times.phase("evaluation"):  # (waits for what the epochs did not hide of its compilation)
        selected_env = selection.eval_env if selection is not None else None
        results = eval_lib.evaluate(run_dir, cfg=cfg, env=env, reference=reference,
                                    eval_env=selected_env or later_eval.wait())
    print(eval_lib.format_table(results), flush=True)
    print(f"[vian_jax] evaluated policy after {_fmt_time(time.perf_counter() - t0)} (eval.json)", flush=True)
    return times.total(), results


def verdict(results: dict, target: float) -> str:
    """What the run's last line says of its evaluation: the success and whether it reached `target`,
    below it with the failed trials by cause (eval.json's "failures", where the task counts them)."""
    success = float(results.get("success_rate", 0.0))
    if success >= target:
        return f"success {success:.2f} in MJX, at its target {target:g} or better"
    causes = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in (results.get("failures") or {}).items() if v)
    return f"success {success:.2f} in MJX{f' ({causes})' if causes else ''}: BELOW its target {target:g}"


def _export_in_folder(cfg: TrainConfig, run_dir: Path, times: PhaseTimes, env, result) -> None:
    """The trained policy's file sets for the robot: policy_export.npz/.json, then policy.onnx (checked
    against the JAX policy) with policy_deploy.json; a missing deploy extra (onnx) is an ImportError that
    the caller reports with its install line."""
    from vian_jax.learn import export

    with times.phase("export"):
        export.export_numpy_policy(run_dir, result.params, env, cfg)
        export.export_deploy(run_dir, result.params, env, cfg, where=run_dir / "policy" / "params.msgpack")


def _write_timings(run_dir: Path, times: PhaseTimes, evaluated: float, failed: dict[str, str] | None = None) -> None:
    """RUN_DIR/timings.json (each phase, the time to the evaluated policy, device, the package versions,
    commit, the steps after the evaluation that failed) and the line that says where the time went."""
    times.write(run_dir / "timings.json", to_evaluated_policy_s=round(evaluated, 3),
                device=f"{jax.device_count()} x {jax.devices()[0].device_kind}", jax=jax.__version__,
                commit=timing.source_commit(), versions=timing.package_versions(), failed_steps=dict(failed or {}))
    print(f"[vian_jax] where the time went: {times.line()} ({evaluated:.1f} s to the evaluated policy;"
          f" {run_dir / 'timings.json'})", flush=True)


def _check_command_line(args: list[str]) -> None:
    """What Hydra would otherwise report in several lines, or not at all, as one ValueError: an unknown
    group option or field, a value of the wrong type, an override that does not parse, a `+key` that
    names no field, a value `config.validate` or the env refuses, a run folder (`run_dir=`, `resume=`)
    that cannot be made or does not exist. All before Hydra makes the run folder.
    With Hydra's flags (`-m` sweeps, `--cfg`, ...) only the `+key` check runs: Hydra composes those itself."""
    overrides = [a for a in args if not a.lstrip("+~").startswith(("hydra.", "hydra/"))]  # Hydra's own settings
    if any(a.startswith("-") for a in args):
        for override in overrides:
            config_lib.check_added_key(override)
        return
    node = config_lib.compose_node(overrides)
    if node.get("resume"):  # the run's own config.yaml is checked when loaded
        config_lib.validate(config_lib.TrainConfig(resume=str(node.resume)), check_paths=True)
        return
    cfg = config_lib.to_object(node)
    config_lib.validate(cfg, check_paths=True)  # the clip too
    prepare(cfg)  # every field's value, the env's and the evaluation's included
    if node.get("run_dir"):
        config_lib.check_run_dir(node.run_dir)


def main(argv: list[str] | None = None) -> None:
    """Hydra entry point (`python -m vian_jax.train key=value ...`)."""
    import os

    from vian_jax.learn import timing

    times = PhaseTimes()
    age = timing.process_age()  # Python's start and the imports so far
    if age is not None:
        times.add("start", age)
    t_main = time.perf_counter()

    import hydra

    from vian_jax import cli

    # Rollout videos render headless; MuJoCo picks its OpenGL backend when first imported.
    os.environ.setdefault("MUJOCO_GL", "egl")
    cli.quiet_third_party()
    config_lib.register()
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    if "--help" in sys.argv[1:] or "-h" in sys.argv[1:]:  # our fields and their docstrings, not Hydra's page
        with cli.cli_errors(ValueError):
            print(cli.train_help(cli.first_of_each_sweep([a for a in sys.argv[1:] if not a.startswith("-")])))
        return
    with cli.cli_errors(ValueError):
        _check_command_line(sys.argv[1:])  # before Hydra makes the run folder or prints its own errors
    sys.argv = [sys.argv[0], *config_lib.env_overrides(sys.argv[1:])]

    @hydra.main(version_base=None, config_path="pkg://vian_jax.conf", config_name="config")
    def _main(node) -> None:
        from hydra.core.hydra_config import HydraConfig
        from omegaconf import OmegaConf

        from vian_jax.learn.ppo import CheckpointError, TrainingDivergedError

        hydra_cfg = HydraConfig.get()
        out_dir = Path(hydra_cfg.runtime.output_dir)
        made = out_dir.is_dir() and not any(out_dir.iterdir())  # Hydra makes the folder before this runs
        try:
            with cli.cli_errors(ValueError, OSError, TrainingDivergedError, CheckpointError, rundir.RunFolderError):
                # resume=: the run's own config.yaml is checked when loaded, not today's defaults with the overrides
                cfg = OmegaConf.to_object(node) if node.get("resume") else config_lib.to_object(node)
                if not cfg.resume and cfg.run_dir is None:
                    cfg = config_lib.replace(cfg, run_dir=str(out_dir))
                times.add("config", time.perf_counter() - t_main)  # Hydra's composition (run adds its checks)
                run(cfg, overrides=list(hydra_cfg.overrides.task), times=times)
                if hydra_cfg.runtime.choices.get("preset") == "smoke":
                    print(cli.smoke_note(cfg), flush=True)
        finally:
            if made:
                rundir.remove_if_empty(out_dir)

    with cli.cli_errors(), cli.one_line_warnings():
        _main()


if __name__ == "__main__":
    main()
