"""A reference on disk: ``.npz`` with :data:`vian_jax.motion.reference.core.FORMAT_VERSION`
(`save_reference`, `load_reference`)."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from vian_jax.motion.reference.core import FORMAT_VERSION, Reference, ReferenceFileError


def save_reference(ref: Reference, path: str | Path) -> Path:
    """Writes ``ref`` to ``path`` (.npz; the suffix is added if missing) with :data:`FORMAT_VERSION`."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = np.array([list(kv) for kv in ref.meta], dtype=str).reshape(-1, 2)
    np.savez(
        path,
        format_version=np.asarray(FORMAT_VERSION, dtype=np.int64),
        foot=np.asarray(ref.foot, dtype=np.float32),
        contact=np.asarray(ref.contact, dtype=np.float32),
        foot_vel=np.asarray(ref.foot_vel, dtype=np.float32),
        beta=np.asarray(ref.beta, dtype=np.float32),
        period=np.asarray(ref.period, dtype=np.float32),
        keyframes=np.asarray(ref.keyframes, dtype=np.int32),
        periodic=np.asarray(bool(ref.periodic)),
        cycles=np.asarray(int(ref.cycles), dtype=np.int64),
        meta=meta,
    )
    return path


def load_reference(path: str | Path) -> Reference:
    """Reads a reference written by :func:`save_reference`.

    Raises :class:`ReferenceFileError` naming the file, the field and what was expected when the
    file is missing, not an .npz, of another :data:`FORMAT_VERSION`, lacks a field, or a field has
    the wrong shape or values.
    """
    path = Path(path)
    if not path.exists():
        raise ReferenceFileError(f"{path}: no such reference file")
    try:
        z = np.load(path, allow_pickle=False)
        data = {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 - anything numpy cannot read is "not a reference"
        raise ReferenceFileError(f"{path}: cannot read as .npz ({e}); expected a file written by save_reference") from None

    def need(name: str, expected: str) -> np.ndarray:
        if name not in data:
            raise ReferenceFileError(f"{path}: field {name!r} is missing; expected {expected}")
        return data[name]

    version = need("format_version", f"format_version = {FORMAT_VERSION}")
    if version.shape != () or int(version) != FORMAT_VERSION:
        raise ReferenceFileError(
            f"{path}: field 'format_version' is {version.tolist()}; expected {FORMAT_VERSION} "
            "(rebuild the reference with this version of vian_jax)"
        )
    foot = need("foot", "(n, 4, 2) float foot trajectory")
    if foot.ndim != 3 or foot.shape[1:] != (4, 2) or foot.shape[0] < 2:
        raise ReferenceFileError(f"{path}: field 'foot' has shape {foot.shape}; expected (n, 4, 2) with n >= 2")
    n = foot.shape[0]
    contact = need("contact", f"({n}, 4) contact indicator")
    if contact.shape != (n, 4) or not np.isin(contact, (0.0, 1.0)).all():
        raise ReferenceFileError(f"{path}: field 'contact' has shape {contact.shape}; expected ({n}, 4) of 0/1")
    vel = need("foot_vel", f"({n}, 4, 2) foot velocity")
    if vel.shape != (n, 4, 2):
        raise ReferenceFileError(f"{path}: field 'foot_vel' has shape {vel.shape}; expected ({n}, 4, 2)")
    beta = need("beta", f"({n},) body angle")
    if beta.shape != (n,):
        raise ReferenceFileError(f"{path}: field 'beta' has shape {beta.shape}; expected ({n},)")
    period = need("period", "a scalar duration in seconds")
    if period.shape != () or not float(period) > 0:
        raise ReferenceFileError(f"{path}: field 'period' is {period.tolist()}; expected a positive scalar [s]")
    keys = need("keyframes", "(k,) int key-frame indices")
    if keys.ndim != 1 or not np.issubdtype(keys.dtype, np.integer) or (keys.size and (keys.min() < 0 or keys.max() >= n)):
        raise ReferenceFileError(f"{path}: field 'keyframes' is {keys.dtype}{keys.shape}; expected (k,) ints in 0..{n - 1}")
    periodic = need("periodic", "a boolean scalar")
    if periodic.shape != () or periodic.dtype != bool:
        raise ReferenceFileError(f"{path}: field 'periodic' is {periodic.dtype}{periodic.shape}; expected a boolean scalar")
    meta = need("meta", "(k, 2) string pairs")
    if meta.ndim != 2 or meta.shape[1] != 2 or meta.dtype.kind != "U":
        raise ReferenceFileError(f"{path}: field 'meta' is {meta.dtype}{meta.shape}; expected (k, 2) strings")
    # files written before time-indexed references existed have no 'cycles': one cycle
    cycles = data.get("cycles", np.asarray(1, dtype=np.int64))
    if (cycles.shape != () or not np.issubdtype(cycles.dtype, np.integer) or int(cycles) < 1 or n % int(cycles)
            or (int(cycles) > 1 and not bool(periodic))):
        raise ReferenceFileError(
            f"{path}: field 'cycles' is {cycles.dtype}{cycles.shape} = {cycles.tolist()}; expected an integer >= 1 "
            f"dividing n = {n} (1 for aperiodic references)"
        )
    for name in ("foot", "foot_vel", "beta"):
        if not np.all(np.isfinite(data[name])):
            raise ReferenceFileError(f"{path}: field {name!r} has NaN/inf; expected finite values")
    return Reference(
        foot=jnp.asarray(foot, jnp.float32),
        contact=jnp.asarray(contact, jnp.float32),
        foot_vel=jnp.asarray(vel, jnp.float32),
        beta=jnp.asarray(beta, jnp.float32),
        period=jnp.asarray(period, jnp.float32),
        keyframes=jnp.asarray(keys, jnp.int32),
        periodic=bool(periodic),
        cycles=int(cycles),
        meta=tuple(sorted((str(a), str(b)) for a, b in meta)),
    )
