"""Seed tables: several trainings at once on one GPU, and one table of their results.

    python -m vian_jax.train -m gait=horse,dog seed=0,1,2,3,4 hydra.launcher.par=4 hydra.launcher.c_engine=true
    python -m vian_jax.sweep RUN_DIR_OR_SWEEP_DIR ... [--out table.md]

The first is Hydra's multirun (`-m`) with this project's launcher (`vian_parallel`, the default of
`conf/config.yaml`; hydra_plugins/vian_jax_launcher): each job of the sweep is its own
``python -m vian_jax.train`` process, `par` at a time on the one GPU, each with 0.9/`par` of its memory
(XLA_PYTHON_CLIENT_MEM_FRACTION), its output in the sweep folder's logs/; with `c_engine` each trained
run is evaluated in the MuJoCo C engine as well (``python -m vian_jax.evaluate RUN engine=mujoco``, on
the CPU). Ctrl-C or SIGTERM stops each running job after its epoch (`run_jobs`). At the end the sweep
folder gets table.md and table.json (`summarize`; the jobs that did not finish named with their cause,
`not_finished`). The second command
writes the same table for run folders that exist (or every run folder under a sweep folder).

A row is a configuration (the runs' settings that differ, the seed left out); its cells are the
mean, min and max over the row's seeds of the success in MJX (eval.json) and in the C engine
(eval_engine-mujoco.json), the mean speed, the epoch of the policy kept (selection.json) and the
time from the command to the evaluated policy (timings.json), with the commits and cards the runs
recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: Settings that never make two runs different rows.
_NOT_A_ROW = ("seed", "run_dir", "resume", "video", "video_seconds", "compilation_cache", "eval.precompile")


@dataclass
class Job:
    """One training of a sweep: its command-line overrides and its run folder."""

    overrides: list[str]
    run_dir: Path
    log: Path
    returncode: int | None = None
    c_engine_returncode: int | None = None
    c_engine_skipped: str | None = None  # why the C-engine evaluation did not run (no policy, an export that failed)
    seconds: float = 0.0
    errors: list[str] = field(default_factory=list)


class SweepStopped(Exception):
    """The sweep was stopped by a signal (SIGINT, SIGTERM) once every job it started had ended."""

    def __init__(self, signum: int):
        super().__init__(signal_name(signum))
        self.signum = signum


def signal_name(signum: int) -> str:
    """"Ctrl-C" for SIGINT, else the signal's name ("SIGTERM")."""
    return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name


class _Stop:
    """SIGINT and SIGTERM while a sweep runs: the first asks every training started to stop after its
    epoch (one SIGINT each, a single run's Ctrl-C) and starts no other; a second kills them at once."""

    def __init__(self, echo):
        self.signum: int | None = None
        self.killed = False
        self._echo, self._previous, self._procs, self._stopped = echo, {}, [], set()

    def __enter__(self) -> _Stop:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)

    def _handle(self, signum, frame) -> None:
        running = sum(proc.poll() is None for proc in self._procs)
        if self.signum is None:
            self.signum = signum
            self._echo(f"[vian_jax] sweep: {signal_name(signum)}: stopping the {running} running trainings after"
                       f" their epoch, starting no other ({signal_name(signum)} again kills them at once)")
        elif not self.killed:
            self.killed = True
            self._echo(f"[vian_jax] sweep: {signal_name(signum)} again: killing the {running} running trainings")
        self.forward(self._procs)

    def forward(self, procs: list[subprocess.Popen]) -> None:
        """What was asked, to each of `procs` still running: one SIGINT each once stopped, SIGKILL once
        killed; `procs` are the ones a later signal goes to."""
        self._procs = procs
        for proc in procs:
            if proc.poll() is not None:
                continue
            if self.killed:
                proc.kill()
            elif self.signum is not None and proc.pid not in self._stopped:
                self._stopped.add(proc.pid)
                proc.send_signal(signal.SIGINT)


def run_jobs(jobs: Sequence[Job], par: int = 1, c_engine: bool = False, mem_fraction: float = 0.9,
             echo=print) -> list[Job]:
    """Runs each job's ``python -m vian_jax.train OVERRIDES run_dir=RUN_DIR video=false``, `par` at a time
    (each with `mem_fraction`/`par` of the GPU's memory when `par` > 1), then with `c_engine` its
    evaluation in the C engine; the output of both goes to the job's log. Returns the jobs with their
    exit codes; a failed job is reported and the others go on. A run with no trained policy (variant=x11)
    has nothing to deploy: its C-engine evaluation is skipped (`Job.c_engine_skipped`).

    The jobs run in their own process group, so that a Ctrl-C at the terminal reaches the sweep alone:
    SIGINT or SIGTERM to the sweep stops every job started after its epoch (`_Stop`; a second kills
    them), starts no other, waits for them to end and raises SweepStopped."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    if par > 1 and "XLA_PYTHON_CLIENT_MEM_FRACTION" not in env:
        env["XLA_PYTHON_CLIENT_MEM_FRACTION"] = f"{mem_fraction / par:.3f}"
    pending, running, done = list(jobs), [], []
    with _Stop(echo) as stop:
        _run(jobs, pending, running, done, par, c_engine, env, stop, echo)
    if stop.signum is not None:
        raise SweepStopped(stop.signum)
    return list(jobs)


def _run(jobs, pending: list[Job], running: list, done: list[Job], par: int, c_engine: bool, env: dict, stop: _Stop,
         echo) -> None:
    """`run_jobs`' loop: starts jobs while there are fewer than `par` running (none once `stop` is asked)
    and records each one's end."""
    t_start = time.perf_counter()
    while (pending and stop.signum is None) or running:
        while pending and len(running) < par and stop.signum is None:
            job = pending.pop(0)
            job.log.parent.mkdir(parents=True, exist_ok=True)
            job.run_dir.parent.mkdir(parents=True, exist_ok=True)  # jobs started together never race to make it
            cmd = [sys.executable, "-m", "vian_jax.train", *job.overrides, f"run_dir={job.run_dir}"]
            if not any(o.startswith("video=") for o in job.overrides):
                cmd.append("video=false")
            handle = open(job.log, "w")
            handle.write(" ".join(cmd) + "\n")
            handle.flush()
            echo(f"[vian_jax] sweep: started {' '.join(job.overrides) or '(defaults)'} -> {job.run_dir} (log {job.log})")
            running.append((job, subprocess.Popen(cmd, stdout=handle, stderr=subprocess.STDOUT, env=env, process_group=0),
                            handle, time.perf_counter(), "train"))
        for item in list(running):
            job, proc, handle, t0, stage = item
            if proc.poll() is None:
                continue
            running.remove(item)
            if stage == "train":
                job.returncode, job.seconds = proc.returncode, time.perf_counter() - t0
                failed_export = export_failure(job.run_dir) if proc.returncode == 0 and c_engine else None
                if proc.returncode == 0 and c_engine and not (job.run_dir / "policy").is_dir():
                    job.c_engine_skipped = "no trained policy (variant=x11 plays its reference open loop): no C-engine evaluation"
                    handle.write(f"\n[vian_jax] sweep: {job.c_engine_skipped}\n")
                elif failed_export is not None:  # the controller's files are not there: nothing to run
                    job.c_engine_skipped = f"export failed ({failed_export}): no C-engine evaluation"
                    handle.write(f"\n[vian_jax] sweep: {job.c_engine_skipped}\n")
                elif proc.returncode == 0 and c_engine and stop.signum is None:
                    cmd = [sys.executable, "-m", "vian_jax.evaluate", str(job.run_dir), "engine=mujoco"]
                    handle.write("\n" + " ".join(cmd) + "\n")
                    handle.flush()
                    ce_env = {**env, "JAX_PLATFORMS": "cpu"}  # the C engine's measures: no GPU memory taken
                    running.append((job, subprocess.Popen(cmd, stdout=handle, stderr=subprocess.STDOUT, env=ce_env,
                                                          process_group=0), handle, time.perf_counter(), "c_engine"))
                    continue
            else:
                job.c_engine_returncode = proc.returncode
            handle.close()
            status = "done" if job.returncode == 0 and job.c_engine_returncode in (None, 0) else \
                "stopped" if job.returncode == 130 and stop.signum is not None else "FAILED"
            done.append(job)
            echo(f"[vian_jax] sweep: {status} {' '.join(job.overrides) or '(defaults)'} in {job.seconds:.0f} s"
                 f" ({len(done)}/{len(jobs)}, {time.perf_counter() - t_start:.0f} s so far)"
                 + (f"; {job.c_engine_skipped}" if job.c_engine_skipped else "")
                 + ("" if status == "done" else f"; see {job.log}"))
        stop.forward([proc for _, proc, *_ in running])  # (also to a job started as the signal came)
        if running:
            time.sleep(0.5)


def _last_error_line(log: Path) -> str | None:
    """The last `[vian_jax] error:` / `interrupted:` line of a log (its message), else the last line
    that names an exception (a traceback's last line), None when there is neither."""
    try:
        lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return None
    for line in reversed(lines):
        for prefix in ("[vian_jax] error: ", "[vian_jax] interrupted: "):
            if line.startswith(prefix):
                return line[len(prefix):]
    for line in reversed(lines):
        if re.match(r"^[A-Za-z_][\w.]*(Error|Exception|Interrupt|Exit)\b:?", line):
            return line
    return None


def failure_cause(job: Job) -> str | None:
    """What became of a job that did not finish, in one line ('failed: ...', 'stopped: ...', 'killed by
    SIGKILL', 'not started'), from the run's FAILED record or the last error line of its log; None
    when it finished."""
    if job.returncode is None:
        return "not started"
    if job.returncode == 0:
        if job.c_engine_returncode in (None, 0):
            return None
        return f"C-engine evaluation failed: {_last_error_line(job.log) or f'exit code {job.c_engine_returncode}'}"
    if job.returncode < 0:
        return f"killed by {signal.Signals(-job.returncode).name}"
    if job.returncode == 130:
        return f"stopped: {_last_error_line(job.log) or 'interrupted'}"
    failed = Path(job.run_dir) / "FAILED"
    if failed.is_file():  # "<time>: <type>: <message>"
        record = failed.read_text(errors="replace").strip().splitlines()
        if record:
            return f"failed: {record[0].split(': ', 1)[-1]} (FAILED)"
    return f"failed: {_last_error_line(job.log) or f'exit code {job.returncode}'}"


def not_finished(jobs: Sequence[Job]) -> list[str]:
    """One line per job that did not finish: the overrides that tell it from the other jobs, what became
    of it (`failure_cause`) and its log."""
    differ = [o for o in dict.fromkeys(o for j in jobs for o in j.overrides) if not all(o in j.overrides for j in jobs)]
    lines = []
    for job in jobs:
        cause = failure_cause(job)
        if cause is None:
            continue
        who = " ".join(o for o in job.overrides if o in differ) or " ".join(job.overrides) or Path(job.run_dir).name
        if cause.endswith(" (FAILED)"):
            cause = cause[: -len(" (FAILED)")] + f" (FAILED; log {job.log})"
        elif cause != "not started":
            cause += f" (log {job.log})"
        lines.append(f"{who}: {cause}")
    return lines


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def export_failure(run_dir: Path) -> str | None:
    """The cause recorded for a run whose export failed after training (timings.json "failed_steps"),
    None when the export did not fail or policy.onnx has been written since (python -m vian_jax.export)."""
    from vian_jax.learn.export import ONNX_FILE

    failed = (_read_json(Path(run_dir) / "timings.json") or {}).get("failed_steps") or {}
    if "export" not in failed or (Path(run_dir) / ONNX_FILE).exists():
        return None
    return str(failed["export"])


def find_runs(paths: Sequence[str | Path]) -> list[Path]:
    """The run folders named, or found under the folders named (a folder with config.yaml is a run)."""
    runs: list[Path] = []
    for p in map(Path, paths):
        if (p / "config.yaml").is_file():
            runs.append(p)
        elif p.is_dir():
            runs.extend(sorted(c.parent for c in p.rglob("config.yaml") if "checkpoints" not in c.parts))
        else:
            raise FileNotFoundError(f"{p}: no such run folder or sweep folder")
    return runs


def run_record(run_dir: Path) -> dict:
    """What the table reads of one run folder (missing parts are None)."""
    from omegaconf import OmegaConf

    from vian_jax.config import flat

    cfg = flat(OmegaConf.load(run_dir / "config.yaml"))
    mjx = _read_json(run_dir / "eval.json") or {}
    engine = _read_json(run_dir / "eval_engine-mujoco.json") or {}
    timings = _read_json(run_dir / "timings.json") or {}
    selection = _read_json(run_dir / "selection.json") or {}
    return {
        "run_dir": str(run_dir), "config": cfg, "seed": cfg.get("seed"),
        "success_mjx": mjx.get("success_rate"), "success_c_engine": engine.get("success_rate"),
        "speed": mjx.get("mean_speed"), "kept_epoch": (selection.get("kept") or {}).get("epoch"),
        "last_epoch": selection.get("last_epoch"),
        "to_evaluated_policy_s": timings.get("to_evaluated_policy_s"), "device": timings.get("device"),
        "jax": timings.get("jax"), "commit": timings.get("commit"), "versions": timings.get("versions") or {},
        "failed_steps": timings.get("failed_steps") or {}, "export_failed": export_failure(run_dir),
    }


def _label(config: dict, keys: Sequence[str]) -> str:
    clip = Path(str(config.get("clip", "?"))).stem
    base = f"{config.get('task', '?')} {clip} {config.get('variant', '?')}"
    extra = " ".join(f"{k}={config.get(k)}" for k in keys if k not in ("task", "clip", "variant"))
    return f"{base} {extra}".strip()


def _stats(values: list) -> dict | None:
    values = [float(v) for v in values if v is not None]
    if not values:
        return None
    return {"mean": statistics.fmean(values), "min": min(values), "max": max(values), "n": len(values)}


def summarize(run_dirs: Sequence[Path]) -> dict:
    """One row per configuration of `run_dirs` (the seed left out): the statistics over its seeds."""
    records = [run_record(Path(r)) for r in run_dirs]
    keys = sorted({k for r in records for k in r["config"]})
    differ = [k for k in keys if not k.startswith(_NOT_A_ROW) and not k.startswith("distributed.")
              and len({json.dumps(r["config"].get(k), sort_keys=True) for r in records}) > 1]
    rows: dict[str, list[dict]] = {}
    for r in records:
        rows.setdefault(_label(r["config"], differ), []).append(r)
    table = []
    for label, rs in rows.items():
        rs.sort(key=lambda r: (r["seed"] is None, r["seed"]))
        table.append({
            "row": label, "seeds": [r["seed"] for r in rs if r["seed"] is not None],
            "per_seed": [{"seed": r["seed"], "success_mjx": r["success_mjx"], "success_c_engine": r["success_c_engine"]}
                         for r in rs],
            "notes": _notes(rs),
            "success_mjx": _stats([r["success_mjx"] for r in rs]),
            "success_c_engine": _stats([r["success_c_engine"] for r in rs]),
            "speed": _stats([r["speed"] for r in rs]), "kept_epoch": _stats([r["kept_epoch"] for r in rs]),
            "to_evaluated_policy_s": _stats([r["to_evaluated_policy_s"] for r in rs]),
            "runs": [r["run_dir"] for r in rs],
        })
    meta = {key: sorted({str(r[key]) for r in records if r[key] is not None})
            for key in ("commit", "device", "jax")}
    return {"rows": table, **meta, "versions": _versions(records, rows), "runs": records}


def _notes(records: list[dict]) -> list[str]:
    """What a row's reader must know of its runs: an export that failed (the MJX result stands, the C
    engine could not evaluate it), another step after the evaluation that failed. Seeds that failed
    alike (the same message but for its numbers) share one note, the first seed's message in it."""
    found: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for r in records:
        who = f"seed {r['seed']}" if r["seed"] is not None else r["run_dir"]
        causes = [("export", r["export_failed"])] if r["export_failed"] else []
        causes += [(step, cause) for step, cause in r["failed_steps"].items() if step != "export"]
        for step, cause in causes:
            found.setdefault((step, re.sub(r"\d+(\.\d+)?(e-?\d+)?", "#", cause)), []).append((who, cause))
    notes = []
    for (step, _), items in found.items():
        whos = ", ".join(w for w, _ in items)
        tail = "; no C-engine evaluation" if step == "export" else ""
        alike = f" (shown for {items[0][0]}; the others alike)" if len(items) > 1 else ""
        notes.append(f"{whos}: {step} failed ({items[0][1]}){alike}{tail}")
    return notes


def _versions(records: list[dict], rows: dict[str, list[dict]]) -> dict:
    """{"same": {package: version}, "differ": {row label: {package: version}}}: the versions that every
    run recorded alike, and per row those that differ between rows (or between a row's runs: joined
    with ' / ')."""
    names = sorted({k for r in records for k in r["versions"]})
    same = {}
    differ: dict[str, dict[str, str]] = {label: {} for label in rows}
    for name in names:
        seen = {str(r["versions"].get(name)) for r in records}
        if len(seen) == 1:
            same[name] = seen.pop()
            continue
        for label, rs in rows.items():
            differ[label][name] = " / ".join(sorted({str(r["versions"].get(name)) for r in rs}))
    return {"same": same, "differ": {k: v for k, v in differ.items() if v}}


def _cell(s: dict | None, fmt: str = "{:.2f}") -> str:
    if s is None:
        return "-"
    if s["n"] == 1 or s["min"] == s["max"]:
        return fmt.format(s["mean"])
    return f"{fmt.format(s['mean'])} ({fmt.format(s['min'])}-{fmt.format(s['max'])})"


def _per_seed(row: dict) -> str:
    """Each seed's 'MJX / C engine' success, '-' where there is none."""
    def one(v):
        return "-" if v is None else f"{v:.2f}"
    return ", ".join(f"{p['seed']}: {one(p['success_mjx'])}/{one(p['success_c_engine'])}" for p in row.get("per_seed", []))


def format_table(summary: dict) -> str:
    """The summary as a Markdown table: mean (min-max) over the seeds, each seed's success, the notes
    (failed exports), and the package versions where they differ between rows."""
    versions = summary.get("versions") or {"same": {}, "differ": {}}
    with_versions = bool(versions["differ"])
    head = ("| row | seeds | success MJX | success C engine | per seed (MJX/C engine) | speed m/s | epoch kept |"
            " to evaluated policy s | notes |" + (" versions |" if with_versions else ""))
    lines = [head, "|" + "---|" * head.count(" |")]
    for r in summary["rows"]:
        engine = _cell(r["success_c_engine"])
        if engine == "-" and any("export failed" in n for n in r.get("notes", [])):
            engine = "export failed"
        cells = [r["row"], ",".join(map(str, r["seeds"])) or "-", _cell(r["success_mjx"]), engine, _per_seed(r),
                 _cell(r["speed"], "{:.3f}"), _cell(r["kept_epoch"], "{:.0f}"), _cell(r["to_evaluated_policy_s"], "{:.0f}"),
                 "; ".join(r.get("notes", [])) or "-"]
        if with_versions:
            cells.append(", ".join(f"{k} {v}" for k, v in versions["differ"].get(r["row"], {}).items()) or "-")
        lines.append("| " + " | ".join(cells) + " |")
    meta = "; ".join(f"{k}: {', '.join(v) or 'not recorded'}" for k, v in
                     (("commit", summary["commit"]), ("card", summary["device"]), ("jax", summary["jax"])))
    common = ", ".join(f"{k} {v}" for k, v in versions["same"].items() if v != "None")
    unfinished = summary.get("not_finished") or []
    return ("\n".join(lines) + f"\n\nMean (min-max) over seeds; {meta}."
            + (f"\nVersions of every run: {common}." if common else "") + "\n"
            + (f"\nNot finished ({len(unfinished)} of the sweep's runs):\n" + "".join(f"- {u}\n" for u in unfinished)
               if unfinished else ""))


def write_table(run_dirs: Sequence[Path], out: Path, not_finished: Sequence[str] = ()) -> dict:
    """`summarize` -> `out` (Markdown) and `out` with suffix .json, with the lines of a sweep's jobs that
    did not finish (`not_finished`) below the table."""
    summary = {**summarize(run_dirs), "not_finished": list(not_finished)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(format_table(summary))
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> None:
    """``python -m vian_jax.sweep PATH... [--out table.md]``: the seed table of existing run folders."""
    from vian_jax import cli

    parser = argparse.ArgumentParser(prog="python -m vian_jax.sweep", description=main.__doc__)
    parser.add_argument("paths", nargs="+", help="run folders, or folders holding run folders (a sweep's)")
    parser.add_argument("--out", help="where to write the table (Markdown; a .json beside it); default: print only")
    args = parser.parse_args(argv)
    with cli.cli_errors(ValueError, OSError):
        runs = find_runs(args.paths)
        if not runs:
            raise ValueError(f"{', '.join(args.paths)}: no run folder (a folder with config.yaml) found")
        summary = write_table(runs, Path(args.out)) if args.out else summarize(runs)
        print(format_table(summary), end="")
        if args.out:
            print(f"[vian_jax] {args.out} and {Path(args.out).with_suffix('.json')} written ({len(runs)} runs)")


if __name__ == "__main__":
    main()
