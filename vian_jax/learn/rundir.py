"""Run folders with one writer: the lock, what a failed start leaves, and what `resume=` may change.

A run folder is written by one process at a time. `RunFolder` takes the folder's `LOCK` file
atomically (`O_CREAT | O_EXCL`) before anything else is written; the file records the holder's pid,
host, start time and command. A second start on a locked folder is refused in one line naming the
holder. A lock whose process is gone (a dead pid on this host, or a pid reused by a later process)
is stale: it is taken over with a message. A lock from another host cannot be checked from here and
is never taken over; the message says which file to delete once that run is known to be gone.

When a start fails (or is interrupted) before anything valuable exists (no checkpoint, no trained
policy), the files it wrote are removed, and the folder too when it is then empty, so the same
command can simply be run again. Otherwise the folder is kept and `FAILED` records the error;
`resume=` prints it before continuing.
"""

from __future__ import annotations

import datetime
import json
import os
import shutil
import socket
import sys
from collections.abc import Sequence
from pathlib import Path

LOCK = "LOCK"
FAILED = "FAILED"

#: Settings `resume=` may change: they do not alter what the checkpoints were trained on.
SAFE_RESUME_KEYS = ("eval.*", "video", "video_seconds", "compilation_cache", "ppo.num_timesteps", "distributed.*")


class RunFolderError(RuntimeError):
    """A run folder cannot be used as asked (locked, or a refused `resume=` override)."""


def _proc_start(pid: int) -> str | None:
    """The process's start time in clock ticks since boot (Linux /proc), to tell a reused pid apart."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[-1].split()
    return None if fields[0] == "Z" else fields[19]  # a zombie has exited


def _alive(holder: dict) -> bool:
    """Whether the lock holder's process still runs (only meaningful on the holder's host)."""
    pid = int(holder["pid"])
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, under another user
    start = _proc_start(pid)
    if Path("/proc/self/stat").exists() and start is None:
        return False  # exited (zombie) or vanished meanwhile
    return holder.get("proc_start") is None or start is None or start == holder["proc_start"]


def describe_holder(holder: dict) -> str:
    """One phrase naming a lock's holder: pid, host, start time and command."""
    return (f"pid {holder.get('pid')} on {holder.get('host')} since {holder.get('started')}"
            f" ({holder.get('command')})")


def read_lock(path: Path) -> dict | None:
    """The lock file's record, or None while it is being written or when it is not a lock record."""
    try:
        holder = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return holder if isinstance(holder, dict) and "pid" in holder and "host" in holder else None


def acquire(run_dir: Path, command: str) -> dict:
    """Takes `run_dir/LOCK` (the folder must exist) and returns the record written; `RunFolderError` if held."""
    path = run_dir / LOCK
    record = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": datetime.datetime.now().isoformat(timespec="seconds"), "command": command,
              "proc_start": _proc_start(os.getpid())}
    for _ in range(5):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            _take_over_if_stale(path)
            continue
        with os.fdopen(fd, "w") as f:
            json.dump(record, f)
        return record
    raise RunFolderError(f"{path}: could not take the lock (other processes keep taking it)")


def _take_over_if_stale(path: Path) -> None:
    """Removes `path` when its holder is gone (with a message); raises `RunFolderError` when it is held."""
    holder = read_lock(path)
    if holder is None:
        if not path.exists():
            return
        raise RunFolderError(f"{path}: the run folder is locked (the lock file is unreadable or being written);"
                             f" delete {path} if no run is using this folder")
    if holder["host"] != socket.gethostname():
        raise RunFolderError(f"{path}: the run folder is in use by {describe_holder(holder)}; that host cannot be"
                             f" checked from here: delete {path} once that run is known to be gone")
    if _alive(holder):
        raise RunFolderError(f"{path}: the run folder is in use by {describe_holder(holder)}")
    # Rename first: of two processes taking over the same stale lock only one rename succeeds.
    aside = path.with_name(f"{LOCK}.stale.{os.getpid()}")
    try:
        os.rename(path, aside)
    except FileNotFoundError:
        return
    if read_lock(aside) != holder:  # a live lock taken in between: put it back
        os.rename(aside, path)
        return
    aside.unlink()
    print(f"[vian_jax] {path}: stale lock of {describe_holder(holder)}: that process is gone; taking the lock over",
          flush=True)


def release(run_dir: Path, record: dict) -> None:
    """Removes `run_dir/LOCK` if it is still the one `record` describes."""
    path = run_dir / LOCK
    if read_lock(path) == record:
        path.unlink()


def has_results(run_dir: Path) -> bool:
    """Whether the folder holds something worth keeping: a checkpoint or a trained policy."""
    ckpt = run_dir / "checkpoints"
    steps = ckpt.is_dir() and any(p.name.isdigit() for p in ckpt.iterdir())
    return steps or (run_dir / "policy" / "params.msgpack").exists()


def checkpoint_steps(run_dir: Path) -> list[int]:
    """The steps of the folder's checkpoints (orbax step folders), ascending."""
    ckpt = run_dir / "checkpoints"
    return sorted(int(p.name) for p in ckpt.iterdir() if p.name.isdigit()) if ckpt.is_dir() else []


def read_metrics(path: str | Path) -> list[dict]:
    """The rows of a run's metrics.jsonl, one per epoch, in order; unreadable lines (a last line cut by
    a killed process) are left out; a missing file has none."""
    path = Path(path)
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue
    return rows


def write_text_atomic(path: Path, text: str) -> None:
    """Writes `path` through a temporary file and a rename, so it is never seen half written: a failed
    or interrupted write (a full disk, Ctrl-C) leaves the old file, and no temporary one."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def override_key(override: str) -> str:
    """The dotted key of a `key=value` command-line override (Hydra's +, ++ and ~ prefixes removed)."""
    return override.split("=", 1)[0].lstrip("+~")


def key_matches(key: str, patterns: Sequence[str]) -> bool:
    """Whether the dotted `key` is one of `patterns` (a pattern `group.*` matching every key of that group)."""
    return any(key == p or (p.endswith(".*") and key.startswith(p[:-1])) for p in patterns)


def split_resume_overrides(overrides: Sequence[str]) -> tuple[list[str], list[str]]:
    """(safe, refused) overrides for `resume=`; `resume=` and `run_dir=` themselves are dropped."""
    safe, refused = [], []
    for o in overrides:
        key = override_key(o)
        if key in ("resume", "run_dir"):
            continue
        (safe if key_matches(key, SAFE_RESUME_KEYS) else refused).append(o)
    return safe, refused


class RunFolder:
    """Context manager holding a run folder's lock; on an exception it cleans up or marks the folder.

    `new`: a fresh run (the folder may exist, but must be empty apart from Hydra's `.hydra`; it is
    created if missing). `writer=False` (processes other than 0 of a multi-host job) takes no lock
    and writes nothing. The outcome of a failure is added to the exception as a note.
    """

    def __init__(self, path: Path, *, new: bool, command: str | None = None, writer: bool = True):
        self.path = Path(path)
        self.new = new
        self.command = command or " ".join(["python -m vian_jax.train", *sys.argv[1:]])
        self.writer = writer
        self._record: dict | None = None
        self._created = False

    def __enter__(self) -> RunFolder:
        if not self.writer:
            return self
        if self.new:
            self._created = not self.path.exists() or not any(self.path.iterdir())
            self.path.mkdir(parents=True, exist_ok=True)
        try:
            self._record = acquire(self.path, self.command)
        except BaseException:
            if self._created:
                remove_if_empty(self.path)
            raise
        if self.new and any(p.name not in (".hydra", LOCK) for p in self.path.iterdir()):
            self._release()
            raise FileExistsError(f"run_dir={str(self.path)!r} exists and is not empty; choose another or pass"
                                  f" resume={self.path}")
        if not self.new:
            failed = self.path / FAILED
            if failed.exists():
                print(f"[vian_jax] {failed}: the previous start of this run failed: {failed.read_text().strip()};"
                      " resuming", flush=True)
                failed.unlink()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.writer:
            return
        try:
            if exc is not None:
                exc.add_note(self._after_failure(exc))
        finally:
            self._release()
        if exc is not None and self._created and remove_if_empty(self.path):
            exc.add_note(f"removed the run folder {self.path}")

    def _release(self) -> None:
        if self._record is not None:
            release(self.path, self._record)
            self._record = None

    def _after_failure(self, exc: BaseException) -> str:
        """Removes what a new run wrote when nothing valuable exists, else writes FAILED; returns what it did."""
        if self.new and not has_results(self.path):
            for p in self.path.iterdir():
                if p.name in (".hydra", LOCK):
                    continue
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink()
            return f"nothing was trained yet: removed what this start wrote in {self.path}"
        if isinstance(exc, KeyboardInterrupt):
            return f"the run folder {self.path} is kept; continue with resume={self.path}"
        stamp = datetime.datetime.now().isoformat(timespec="seconds")
        write_text_atomic(self.path / FAILED, f"{stamp}: {type(exc).__name__}: {exc}\n")
        return f"the run folder is kept ({self.path / FAILED} records the error); resume={self.path} continues it"


def remove_if_empty(path: Path) -> bool:
    """Removes the folder `path` if it exists and is empty; returns whether it did."""
    try:
        path.rmdir()
    except OSError:  # not empty, or gone
        return False
    return True
