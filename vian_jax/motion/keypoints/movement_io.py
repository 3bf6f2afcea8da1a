"""Other pose tools' files (SLEAP, LightningPose, Anipose, NWB) through the `movement` package.

`movement` (PyPI, ``pip install "vian_jax[formats]"``) reads each tool's files into one xarray
layout; `read_with_movement` turns that into the `DlcTable` that `load_keypoints` cleans, so
likelihood cut-off, gap filling and swap repair are the same for every tool. DeepLabCut files
are read by `vian_jax.motion.keypoints.dlc` unless ``source_software="DeepLabCut"`` asks for `movement`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vian_jax.motion.keypoints.dlc import check_file, DlcTable, frame_numbers
from vian_jax.motion.keypoints.errors import KeypointsError

#: The `source_software` names `movement` takes (poses).
SOFTWARE: tuple[str, ...] = ("DeepLabCut", "SLEAP", "LightningPose", "Anipose", "NWB")
#: Files read through `movement` without being told: SLEAP projects and NWB files.
SOFTWARE_BY_SUFFIX: dict[str, str] = {".slp": "SLEAP", ".nwb": "NWB"}


def read_with_movement(path: str | Path, source_software: str) -> DlcTable:
    """A pose file read by `movement.io.load_dataset`, as a `DlcTable` (x, y, likelihood per
    individual and keypoint; rows at movement's frame numbers).

    Raises:
        KeypointsError: `movement` missing, an unknown `source_software`, or a file it cannot read
            (its message, first line).
    """
    path = check_file(path)
    names = {s.lower(): s for s in SOFTWARE}
    software = names.get(str(source_software).lower())
    if software is None:
        raise KeypointsError(f"{path}: source_software={source_software!r}: expected one of {list(SOFTWARE)}")
    try:
        from movement.io import load_dataset
    except ImportError:
        raise KeypointsError(
            f'{path}: reading {software} files needs the movement package: pip install "vian_jax[formats]"'
        ) from None
    try:
        ds = load_dataset(path, source_software=software)
    except Exception as e:  # noqa: BLE001 - movement raises its readers' many error types
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise KeypointsError(f"{path}: movement cannot read it as a {software} file: {first}") from None
    pos = ds["position"].transpose("time", "individuals", "keypoints", "space").values.astype(np.float64)
    conf = ds["confidence"].transpose("time", "individuals", "keypoints").values.astype(np.float64)
    if pos.shape[-1] != 2:
        raise KeypointsError(f"{path}: {pos.shape[-1]}-D positions; expected 2-D image keypoints")
    individuals = [str(i) for i in ds["individuals"].values]
    keypoints = [str(k) for k in ds["keypoints"].values]
    inds: list[str | None] = list(individuals) if len(individuals) > 1 else [None]
    columns = [(ind, kp, c) for ind in inds for kp in keypoints for c in ("x", "y", "likelihood")]
    values = np.concatenate([pos, conf[..., None]], axis=-1).reshape(pos.shape[0], -1)
    index = tuple(str(int(t)) for t in ds["time"].values)
    rows = tuple(range(1, len(index) + 1))
    return DlcTable(
        source=str(path),
        scorer=software,
        columns=tuple(columns),
        values=values,
        index=index,
        labelled=False,
        frames=frame_numbers(index, rows, path, "row"),
        row_lines=rows,
    )
