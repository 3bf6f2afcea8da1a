"""Orbax checkpoints of a run's training state, each with a manifest of its files' checksums.

Orbax writes a step into a temporary folder and renames it when complete, so a process killed
during a save leaves the earlier checkpoints intact; it does not notice a file that changed after it
was written (flipped bytes restore silently, with whatever values they decode to). So each save is
followed by a manifest, `<step>/MANIFEST_FILE`: the size and SHA-256 of every file of the step,
written last, through a temporary file and a rename. A step without its manifest is therefore
incomplete (the process stopped between the two), except in a folder where no step has one (written
before manifests existed): those restore unverified, with a line saying so.

`Checkpointer.restore_latest` tries the steps newest first. A step fails when its manifest is
missing or unreadable, a file is missing, has another size or another checksum, orbax cannot
restore it, or a floating-point value of the restored training state is not finite. Each newer step that fails is named in
one line (which file, why) and moved to `checkpoints_skipped/<step>` (never deleted), and the run goes
on from the newest step that passes.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import threading
from collections.abc import Callable, Iterable
from pathlib import Path

import jax
import numpy as np

#: The checksum manifest inside each step folder (written after orbax has finished the step).
MANIFEST_FILE = "vian_manifest.json"
MANIFEST_VERSION = 1


class CheckpointError(RuntimeError):
    """No checkpoint of a run folder restores."""


class CheckpointDamaged(ValueError):
    """A checkpoint's files do not match its manifest, or it restores non-finite values (the message says which)."""


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _step_files(step_dir: Path) -> list[Path]:
    return sorted(p for p in step_dir.rglob("*") if p.is_file() and p.name != MANIFEST_FILE)


def file_entry(path: Path) -> dict:
    """{size, sha256} of a file, as a manifest records it."""
    return {"size": path.stat().st_size, "sha256": file_digest(path)}


def write_manifest(step_dir: Path, names: Iterable[str] | None = None, sources: dict[str, dict] | None = None) -> Path:
    """Writes `step_dir/MANIFEST_FILE`: {relative path: {size, sha256}} of every other file, atomically.

    With `names` (paths relative to `step_dir`) only those files are recorded, beside the entries the
    manifest already holds: a run folder's manifest lists the files that must not change
    (`vian_jax.learn.runs.record_files`), not the ones its commands add. `sources` records files
    outside the folder that it was made from ({role: {path, size, sha256}}, e.g. a run's clip), kept
    across later updates."""
    record = {"files": {}, "sources": {}}
    if names is not None and (step_dir / MANIFEST_FILE).is_file():
        record = read_manifest(step_dir, CheckpointDamaged)
    if names is None:
        files = {str(p.relative_to(step_dir)): file_entry(p) for p in _step_files(step_dir)}
    else:
        files = {**record["files"], **{name: file_entry(step_dir / name) for name in names}}
    out = {"version": MANIFEST_VERSION, "algorithm": "sha256", "scope": "folder" if names is None else "listed",
           "files": files}
    if record.get("sources") or sources:
        out["sources"] = {**record.get("sources", {}), **(sources or {})}
    path = step_dir / MANIFEST_FILE
    tmp = step_dir / f".{MANIFEST_FILE}.tmp"
    with open(tmp, "w") as f:
        json.dump(out, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def read_manifest(step_dir: Path, error: type[ValueError]) -> dict:
    """`step_dir`'s manifest: {"files": {relative path: {size, sha256}}, "scope": "folder" (it lists
    every file) or "listed", "sources": {...}}; `error` naming it when it is missing or unreadable."""
    path = step_dir / MANIFEST_FILE
    if not path.is_file():
        raise error(f"{path}: missing (the checkpoint's checksums are written last: the save did not finish)")
    try:
        record = json.loads(path.read_text())
        files = {str(name): {"size": int(entry["size"]), "sha256": str(entry["sha256"])}
                 for name, entry in record["files"].items()}
        sources = dict(record.get("sources", {}))
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        raise error(f"{path}: not a readable manifest ({type(err).__name__}: {err})") from None
    return {"files": files, "scope": record.get("scope", "folder"), "sources": sources}


def verify_manifest(step_dir: Path, names: Iterable[str] | None = None, error: type[ValueError] | None = None) -> None:
    """`error` (default CheckpointDamaged) naming the first file that differs from `step_dir`'s
    manifest (or the manifest itself: missing, not valid JSON); returns None when every file matches.

    With `names`, only those files are checked (each must be listed); without, every listed file,
    and a manifest of the whole folder also refuses a file it does not list."""
    error = error or CheckpointDamaged
    record = read_manifest(step_dir, error)
    files, whole_folder = record["files"], record["scope"] == "folder"
    for name in (files if names is None else names):
        p = step_dir / name
        if name not in files:
            raise error(f"{p}: not in {step_dir / MANIFEST_FILE} (added or replaced after it was written)")
        if not p.is_file():
            raise error(f"{p}: missing (listed in {MANIFEST_FILE})")
        size = files[name]["size"]
        if p.stat().st_size != size:
            raise error(f"{p}: {p.stat().st_size} bytes, {size} when saved (cut short or changed)")
        if file_digest(p) != files[name]["sha256"]:
            raise error(f"{p}: its SHA-256 differs from the one saved in {MANIFEST_FILE} (the file changed on disk)")
    if names is None and whole_folder:
        extra = [p for p in _step_files(step_dir) if str(p.relative_to(step_dir)) not in files and not p.name.startswith(".")]
        if extra:
            raise error(f"{extra[0]}: not in {MANIFEST_FILE} (added after the save)")


def non_finite_leaf(payload) -> str | None:
    """The key path of the first floating-point leaf of `payload` holding a NaN or an infinity, or None."""
    for key_path, leaf in jax.tree_util.tree_flatten_with_path(payload)[0]:
        x = np.asarray(leaf)
        if np.issubdtype(x.dtype, np.floating) and not np.all(np.isfinite(x)):
            return jax.tree_util.keystr(key_path)
    return None


class Checkpointer:
    """Orbax checkpoints of the whole training state under `directory` (keeps the newest few), each
    with its checksum manifest (module docstring).

    `restore_latest` falls back to the newest checkpoint that verifies and restores; the newer ones
    that do not are moved aside (never deleted).
    """

    def __init__(self, directory: str | Path, max_to_keep: int = 3):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        self.directory = Path(directory).resolve()
        self.manager = ocp.CheckpointManager(
            self.directory, options=ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
        )

    @property
    def skipped_directory(self) -> Path:
        """Where checkpoints that do not restore are moved (beside `directory`)."""
        return self.directory.with_name(f"{self.directory.name}_skipped")

    def step_directory(self, step: int) -> Path:
        return self.directory / str(step)

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def save(self, env_steps: int, payload: dict) -> None:
        """Saves `payload` as step `env_steps`, then its manifest; returns when both are complete on
        disk (a run killed after its "epoch N" line resumes from epoch N)."""
        self.manager.save(env_steps, args=self._ocp.args.StandardSave(payload))
        self.manager.wait_until_finished()
        write_manifest(self.step_directory(env_steps))

    def wait_until_finished(self) -> None:
        """Returns when every started save is complete on disk."""
        self.manager.wait_until_finished()

    def _verified(self) -> bool:
        """Whether this folder's checkpoints carry manifests (False: all written before manifests existed)."""
        return any((self.step_directory(s) / MANIFEST_FILE).is_file() for s in self.manager.all_steps())

    def newest_verified_step(self) -> int | None:
        """The newest step whose files match its manifest (what a resume would restore), or None; in a
        folder written before manifests existed, the newest step."""
        if not self._verified():
            return self.latest_step()
        for step in sorted(self.manager.all_steps(), reverse=True):
            try:
                verify_manifest(self.step_directory(step))
            except CheckpointDamaged:
                continue
            return step
        return None

    def restore(self, template: dict, step: int | None = None, verify: bool = True) -> dict:
        """The payload of `step` (default the newest), shaped as `template`. With `verify`, its files
        are first checked against its manifest (where the folder's checkpoints carry manifests) and
        the restored training state's floating-point values after (the payload's `state`, or the
        whole payload where it has none: other entries, such as a score of -inf for "none yet", may
        be infinite); CheckpointDamaged says what failed."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no checkpoint in {self.directory}")
        if verify and self._verified():
            verify_manifest(self.step_directory(step))
        abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct(np.shape(x), np.asarray(x).dtype), template)
        payload = self.manager.restore(step, args=self._ocp.args.StandardRestore(abstract))
        if verify:
            state = payload.get("state", payload) if isinstance(payload, dict) else payload
            bad = non_finite_leaf(state)
            if bad is not None:
                where = "['state']" if state is not payload else ""
                raise CheckpointDamaged(f"{self.step_directory(step)}: restored {where}{bad} holds non-finite values")
        return payload

    def restore_latest(self, template: dict, log: Callable[[str], None] = print) -> tuple[int, dict] | None:
        """(step, payload) of the newest checkpoint that verifies and restores; None when there is none.

        Each newer checkpoint that fails is reported through `log` (one line: which, why, where it
        went) and moved to `skipped_directory`, so that later saves (and orbax's `max_to_keep`
        clean-up) neither stop at it nor delete it. When none restores, nothing is moved and
        `CheckpointError` lists why each failed. A folder whose checkpoints carry no manifests
        (written by an earlier version) restores unverified, and `log` says so.
        """
        if self.manager.all_steps() and not self._verified():
            log(f"[vian_jax] the checkpoints in {self.directory} carry no checksums (written before {MANIFEST_FILE}"
                " existed): restored without verifying their files")
        failed = []
        for step in sorted(self.manager.all_steps(), reverse=True):
            try:
                payload = self.restore(template, step)
            except CheckpointDamaged as err:
                failed.append((step, str(err)))
                continue
            except Exception as err:  # noqa: BLE001 - a damaged checkpoint fails in many ways (JSON, tensorstore, OS)
                failed.append((step, _why_unreadable(self.step_directory(step), err)))
                _quiet_abandoned_orbax_reads()
                continue
            for bad, why in failed:
                moved = self._set_aside(bad)
                log(f"[vian_jax] checkpoint {self.step_directory(bad)} skipped: {why}; moved to {moved}")
            if failed:
                self.manager.reload()
            return step, payload
        if failed:
            raise CheckpointError(f"no checkpoint in {self.directory} restores: "
                                  + "; ".join(f"step {step}: {why}" for step, why in failed))
        return None

    def _set_aside(self, step: int) -> Path:
        self.skipped_directory.mkdir(exist_ok=True)
        target = self.skipped_directory / str(step)
        n = 1
        while target.exists():
            target = self.skipped_directory / f"{step}.{n}"
            n += 1
        self.step_directory(step).rename(target)
        return target


def _quiet_abandoned_orbax_reads() -> None:
    """After a failed restore, orbax's other reads of that checkpoint are left as coroutines that
    raise when they are collected, and Python prints each one ("Exception ignored in: <coroutine
    ...>") with a traceback, and tensorstore finishes some of those reads after orbax closed its
    event loop, each printing "RuntimeError: Event loop is closed" with a traceback. The failure is
    already reported in one line, so from now on this process's unraisable-exception, exception and
    thread-exception hooks drop those two kinds and pass every other one on to the hooks they had
    (installed once)."""
    previous = sys.unraisablehook
    if getattr(previous, "_vian_orbax_filter", False):
        return

    def hook(unraisable) -> None:
        code = getattr(unraisable.object, "cr_code", None)
        if code is not None and "orbax" in code.co_filename:
            return
        if _loop_closed(unraisable.exc_value):
            return  # tensorstore finishing one of those reads after orbax closed its event loop
        previous(unraisable)

    hook._vian_orbax_filter = True
    sys.unraisablehook = hook

    printed, threaded = sys.excepthook, threading.excepthook

    def excepthook(exc_type, exc, tb) -> None:  # tensorstore's callbacks report through PyErr_Print
        if not _loop_closed(exc):
            printed(exc_type, exc, tb)

    def thread_hook(args) -> None:
        if not _loop_closed(args.exc_value):
            threaded(args)

    sys.excepthook, threading.excepthook = excepthook, thread_hook


def _loop_closed(exc: BaseException | None) -> bool:
    return isinstance(exc, RuntimeError) and str(exc) == "Event loop is closed"


def _why_unreadable(step_dir: Path, err: Exception) -> str:
    """One line on why the checkpoint in `step_dir` did not restore, naming the file where it can."""
    import re

    texts, cause = [], err
    while cause is not None and len(texts) < 8:  # orbax wraps tensorstore's error
        texts.append(re.sub(r"\s*(\[tensorstore_spec=|See full TensorStore details).*", "", " ".join(str(cause).split())))
        cause = cause.__cause__ or cause.__context__
    if isinstance(err, json.JSONDecodeError):
        for path in sorted(step_dir.rglob("*METADATA*")):
            try:
                json.loads(path.read_text())
            except ValueError:
                return f"{path}: not valid JSON ({err})"
            except OSError:
                continue
    short = re.search(r"(Requested byte range \S+ \S+ is not valid for value of size (\d+))", " ".join(texts))
    if short:  # a data file cut short: name the file of that size
        cut = [p for p in step_dir.rglob("*") if p.is_file() and p.stat().st_size == int(short[2])]
        if len(cut) == 1:
            return f"{cut[0]}: cut short ({short[1]})"
    ranged = re.search(r'(Error reading Byte range \S+ \S+) of local file "([^"]+)"', " ".join(texts))
    if ranged:  # tensorstore could not read a range of one file (cut short, or damaged): name that file
        return f"{ranged[2]}: unreadable ({ranged[1]})"
    return f"{type(err).__name__}: {texts[0][:300]}"
