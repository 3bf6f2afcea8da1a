"""Reading and writing the table formats that DeepLabCut writes.

Three DeepLabCut layouts are read, as CSV (pure Python, no pandas needed) or as HDF5 (`pandas.read_hdf`, which
needs PyTables: ``pip install "vian_jax[h5]"``):

- single animal, video analysis: header rows ``scorer / bodyparts / coords`` with coords
  ``x, y, likelihood`` and one index column of frame numbers;
- multi-animal (maDLC): header rows ``scorer / individuals / bodyparts / coords``;
- labelled data (``CollectedData_<scorer>.csv``): coords ``x, y`` only, empty cells for unlabelled
  points, an index of image paths in one column (``labeled-data/video/img001.png``) or in three
  (``labeled-data, video, img001.png``).

A CSV whose first row is a flat table's header (``nose_x, nose_y, ...``, SLEAP's ``nose.x, ...``)
goes to `vian_jax.motion.keypoints.flat`.

`write_dlc_csv` writes the first two layouts, `write_labelled_csv` the third, plus an optional JSON sidecar (fps, image size and any
metadata) that `load_keypoints` reads.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vian_jax.motion.keypoints.errors import KeypointsError

#: Scorer name written by `write_dlc_csv` unless told otherwise (DeepLabCut's naming pattern:
#: network, project, shuffle and training iterations).
DEFAULT_SCORER = "DLC_resnet50_vianSideViewJan1shuffle1_100000"
_COORDS = ("x", "y", "likelihood")
_HEADER_LEVELS = ("scorer", "individuals", "bodyparts", "coords")
#: Individual name maDLC uses for "unique" body parts that belong to no animal.
_UNIQUE_INDIVIDUAL = "single"
#: The HDF5 format signature; it sits at byte 0 or, after a user block, at 512, 1024, 2048, ...
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


@dataclass(frozen=True)
class DlcTable:
    """A DeepLabCut table after parsing, before any mapping or cleaning."""

    source: str
    """The file it was read from."""
    scorer: str
    columns: tuple[tuple[str | None, str, str], ...]
    """(individual or None, bodypart, coord) per column of `values`."""
    values: np.ndarray
    """(T, n_columns) float64; NaN where a cell was empty or NaN."""
    index: tuple[str, ...]
    """Row labels: frame numbers or image paths, as strings."""
    labelled: bool
    """True for labelled data (x, y only, no likelihood column)."""
    frames: np.ndarray
    """(T,) int frame number of each row: the index itself, or the integer ending an image name."""
    row_lines: tuple[int, ...]
    """Where each row is in the file: its line (CSV) or its 1-based row (HDF5), for messages."""
    skipped_lines: tuple[int, ...] = ()
    """CSV lines skipped for a wrong cell count (``skip_bad_rows``)."""
    unread_columns: tuple[str, ...] = ()
    """Columns of a flat table that hold no body-part coordinate (e.g. SLEAP's instance.score)."""
    layout: str = "DeepLabCut"
    """The file's layout: "DeepLabCut" (header rows), "flat table" (one header row) or the tool read by movement."""

    @property
    def individuals(self) -> tuple[str, ...]:
        """Individuals in column order ('' never appears; empty for single-animal files)."""
        out: list[str] = []
        for ind, _, _ in self.columns:
            if ind is not None and ind not in out:
                out.append(ind)
        return tuple(out)

    def bodyparts(self, individual: str | None = None) -> tuple[str, ...]:
        """Body parts of one individual (or of the single animal), in column order."""
        out: list[str] = []
        for ind, bp, _ in self.columns:
            if ind == individual and bp not in out:
                out.append(bp)
        return tuple(out)

    def series(self, individual: str | None, bodypart: str) -> tuple[np.ndarray, np.ndarray]:
        """(xy (T, 2), likelihood (T,)) of one body part.

        Labelled data has no likelihood: it is 1 where both x and y were labelled, else 0.
        """
        col = {(ind, bp, c): i for i, (ind, bp, c) in enumerate(self.columns)}
        try:
            x = self.values[:, col[(individual, bodypart, "x")]]
            y = self.values[:, col[(individual, bodypart, "y")]]
        except KeyError:
            raise KeypointsError(
                f"{self.source}: body part {bodypart!r} has no x/y columns"
                + (f" for individual {individual!r}" if individual is not None else "")
            ) from None
        xy = np.stack([x, y], axis=-1)
        key = (individual, bodypart, "likelihood")
        if key in col:
            lik = self.values[:, col[key]].copy()
        else:
            lik = np.where(np.isfinite(xy).all(axis=-1), 1.0, 0.0)
        return xy, lik


def check_file(path: str | Path) -> Path:
    """`path` as a Path if it is a non-empty file; else a one-line KeypointsError saying what it is."""
    path = Path(path)
    if not path.exists():
        raise KeypointsError(f"{path}: no such file")
    if path.is_dir():
        raise KeypointsError(f"{path}: is a directory; expected a DeepLabCut .csv or .h5 file")
    if path.stat().st_size == 0:
        raise KeypointsError(f"{path}: the file is empty; expected a DeepLabCut .csv or .h5 file")
    return path


def read_dlc(path: str | Path, *, skip_bad_rows: bool = False) -> DlcTable:
    """Read a DeepLabCut CSV or HDF5 file (any of the three layouts in the module docstring).

    A CSV data row whose cell count differs from the header's is an error naming its line, or,
    with ``skip_bad_rows``, left out (its frame becomes a gap) and listed in ``skipped_lines``.
    """
    path = check_file(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _read_csv(path, skip_bad_rows)
    if suffix in (".h5", ".hdf5", ".hdf"):
        return _read_h5(path)
    raise KeypointsError(
        f"{path}: unknown keypoint file format {path.suffix!r}; expected a DeepLabCut .csv or .h5 file"
    )


def _parse_float(cell: str, path: Path, row: int, col: int) -> float:
    cell = cell.strip()
    if cell == "" or cell.lower() in ("nan", "na", "none"):
        return math.nan
    try:
        return float(cell)
    except ValueError:
        raise KeypointsError(
            f"{path}: row {row + 1}, column {col + 1}: {cell!r} is not a number "
            "(expected x, y or likelihood values below the DeepLabCut header rows)"
        ) from None


def _read_csv(path: Path, skip_bad_rows: bool = False) -> DlcTable:
    from vian_jax.motion.keypoints import flat

    numbered = flat.read_rows(path)
    rows = [r for _, r in numbered]
    if rows and rows[0][0].strip().lower() != "scorer" and flat.looks_flat(rows[0]):
        fields = flat.read_flat_csv(path, numbered)
        return DlcTable(**fields, frames=frame_numbers(fields["index"], fields["row_lines"], path, "line"))
    if not rows or rows[0][0].strip().lower() != "scorer":
        first = rows[0][:3] if rows else []
        raise KeypointsError(
            f"{path}: unknown format: the first cell is {first[0] if first else '(empty file)'!r}; "
            "expected a DeepLabCut CSV whose header rows start with 'scorer', then optionally "
            "'individuals', then 'bodyparts' and 'coords', or a flat table with one header row of "
            "<part>_x, <part>_y [, <part>_likelihood] (or <part>.x, <part>.y [, <part>.score]) columns"
        )
    levels: dict[str, list[str]] = {}
    n_header = 0
    for r in rows:
        label = r[0].strip().lower() if r else ""
        if label in _HEADER_LEVELS and label not in levels:
            levels[label] = r
            n_header += 1
        else:
            break
    for need in ("bodyparts", "coords"):
        if need not in levels:
            raise KeypointsError(
                f"{path}: unknown format: header row {need!r} is missing "
                f"(found header rows {list(levels)}; expected scorer / [individuals] / bodyparts / coords)"
            )
    width = max(len(r) for r in levels.values())
    for k, r in levels.items():
        levels[k] = r + [""] * (width - len(r))
    coords_row = [c.strip() for c in levels["coords"]]
    # Index columns: the leading cells whose coords entry is not a coordinate name.
    n_index = 1
    while n_index < width and coords_row[n_index] not in _COORDS:
        n_index += 1
    if n_index >= width:
        raise KeypointsError(
            f"{path}: the 'coords' header row names no x / y / likelihood columns"
        )
    data = numbered[n_header:]
    # pandas writes a row of index names when the index is named: labels but no values.
    if data and all(c.strip() == "" for c in data[0][1][n_index:]) and any(
        not _is_number(c) for c in data[0][1][:n_index] if c.strip()
    ):
        data = data[1:]
    bad = [(n, len(r)) for n, r in data if len(r) != width]
    if bad and not skip_bad_rows:
        n, k = bad[0]
        more = f" (and {len(bad) - 1} more rows: lines {_line_list([b[0] for b in bad[1:]])})" if len(bad) > 1 else ""
        raise KeypointsError(
            f"{path}: line {n} has {k} cells, the header {width}{more}; a cell missing or added would shift "
            "the rest of the row into the wrong columns. Repair the file, or pass skip_bad_rows=true to "
            "leave such rows out (their frames become gaps)"
        )
    skipped = tuple(n for n, _ in bad)
    data = [(n, r) for n, r in data if len(r) == width]
    columns: list[tuple[str | None, str, str]] = []
    for j in range(n_index, width):
        coord = coords_row[j]
        if coord not in _COORDS:
            raise KeypointsError(
                f"{path}: column {j + 1} has coords {coord!r}; expected one of {list(_COORDS)}"
            )
        bp = levels["bodyparts"][j].strip()
        ind = levels["individuals"][j].strip() if "individuals" in levels else None
        columns.append((ind, bp, coord))
    _check_unique_columns(columns, path, first=n_index + 1)
    values = np.full((len(data), len(columns)), np.nan)
    index: list[str] = []
    for i, (n, r) in enumerate(data):
        index.append("/".join(c.strip() for c in r[:n_index] if c.strip()))
        for j in range(n_index, width):
            values[i, j - n_index] = _parse_float(r[j], path, n - 1, j)
    scorers = [c.strip() for c in levels["scorer"][n_index:] if c.strip()]
    lines = tuple(n for n, _ in data)
    return DlcTable(
        source=str(path),
        scorer=scorers[0] if scorers else "",
        columns=tuple(columns),
        values=values,
        index=tuple(index),
        labelled=not any(c == "likelihood" for _, _, c in columns),
        frames=frame_numbers(index, lines, path, "line"),
        row_lines=lines,
        skipped_lines=skipped,
    )


def _line_list(lines: Sequence[int], most: int = 10) -> str:
    """'3, 7, 9' (at most `most` numbers, then '...')."""
    return ", ".join(str(n) for n in lines[:most]) + (", ..." if len(lines) > most else "")


def _check_unique_columns(columns: Sequence[tuple[str | None, str, str]], path: Path, first: int) -> None:
    """Two columns for the same (individual, body part, coord) are an error (1-based file columns)."""
    seen: dict[tuple[str | None, str, str], int] = {}
    for j, key in enumerate(columns):
        if key in seen:
            name = key[1:] if key[0] is None else key
            raise KeypointsError(
                f"{path}: columns {seen[key] + first} and {j + first} are both {name}; expected each "
                "body part's x, y (and likelihood) once per individual"
            )
        seen[key] = j


def frame_number(label: str) -> int | None:
    """The frame number a row label stands for: an integer index (``"12"``), or the integer ending
    an image name (``labeled-data/v/img0123.png`` -> 123, Horse-10's ``.../0231.png`` -> 231);
    None when there is none."""
    label = label.strip()
    if label.isdigit():
        return int(label)
    m = re.search(r"(\d+)$", Path(label.replace("\\", "/")).stem)
    return int(m.group(1)) if m else None


def frame_numbers(index: Sequence[str], where: Sequence[int], path: Path, unit: str) -> np.ndarray:
    """(T,) frame numbers of a table's rows, checked: readable, from one video, strictly increasing.

    `where` locates each row in the file (its `unit`: "line" or "row") for the messages.
    """
    frames = []
    for label, n in zip(index, where):
        f = frame_number(label)
        if f is None:
            raise KeypointsError(
                f"{path}: {unit} {n}: cannot read a frame number from the row label {label!r}; expected "
                "an integer frame index or an image name ending in its number (img0123.png)"
            )
        frames.append(f)
    folders = (lab.replace("\\", "/").rpartition("/")[0] for lab in index)
    videos = sorted({f for f in folders if f})
    if len(videos) > 1:
        raise KeypointsError(
            f"{path}: the rows come from {len(videos)} videos ({', '.join(videos[:4])}"
            f"{', ...' if len(videos) > 4 else ''}); one clip is one video: use that video's "
            "labeled-data/<video>/CollectedData_<scorer>.csv"
        )
    out = np.asarray(frames, dtype=np.int64)
    back = np.flatnonzero(np.diff(out) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise KeypointsError(
            f"{path}: frame numbers must increase from row to row: {unit} {where[i]} ({index[i]!r}, frame "
            f"{out[i]}) comes after {unit} {where[i - 1]} ({index[i - 1]!r}, frame {out[i - 1]})"
            + (f"; {back.size - 1} more such rows" if back.size > 1 else "")
        )
    return out


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _hdf5_signature_at(path: Path) -> bool:
    """True if the file starts with the HDF5 signature (at byte 0, 512, 1024, ...)."""
    size = path.stat().st_size
    with path.open("rb") as f:
        offset = 0
        while offset + len(_HDF5_SIGNATURE) <= size:
            f.seek(offset)
            if f.read(len(_HDF5_SIGNATURE)) == _HDF5_SIGNATURE:
                return True
            offset = 512 if offset == 0 else 2 * offset
    return False


def _hdf5_reason(err: Exception) -> str:
    """One phrase for a PyTables error: for HDF5's own back trace (its first line says only "HDF5
    error back trace") the innermost reason, a cut-short file in words."""
    import re

    text = str(err).strip()
    cut = re.search(r"truncated file: eof = (\d+).*stored_eof = (\d+)", text)
    if cut:
        return f"the file is cut short ({cut[1]} of its {cut[2]} bytes: a copy or download that did not finish?)"
    if text.startswith("HDF5 error back trace"):
        reasons = [line.strip() for line in text.splitlines()
                   if line.startswith("    ") and not line.strip().startswith("File ")]
        if reasons:
            return f"damaged HDF5 file ({reasons[-1]})"
    return text.splitlines()[0] if text else type(err).__name__


def _read_h5(path: Path) -> DlcTable:
    if not _hdf5_signature_at(path):
        with path.open("rb") as f:
            head = f.read(24).decode("utf-8", "replace")
        hint = "; it looks like a CSV: rename it to .csv" if head.lower().startswith("scorer") else ""
        raise KeypointsError(f"{path}: not an HDF5 file (it starts with {head!r}){hint}")
    try:
        import pandas as pd
        import tables  # noqa: F401  (pandas.read_hdf needs PyTables)
    except ImportError as e:
        raise KeypointsError(
            f"{path}: reading DeepLabCut .h5 files needs pandas and PyTables ({e.name} is not "
            'installed): pip install "vian_jax[h5]", or export the file to CSV'
        ) from None
    try:
        with pd.HDFStore(path, mode="r") as store:
            keys = store.keys()
            if not keys:
                raise KeypointsError(
                    f"{path}: the HDF5 file holds no pandas table (DeepLabCut writes one, "
                    "'df_with_missing'); for a SLEAP analysis file pass source_software=SLEAP"
                )
            key = "/df_with_missing" if "/df_with_missing" in keys else keys[0]
            if len(keys) > 1 and key != "/df_with_missing":
                raise KeypointsError(
                    f"{path}: the HDF5 file holds several tables {keys}; expected one "
                    "(DeepLabCut writes 'df_with_missing')"
                )
            df = store[key]
    except KeypointsError:
        raise
    except Exception as e:  # PyTables raises many types for damaged HDF5 files
        raise KeypointsError(f"{path}: cannot read as a DeepLabCut HDF5 file: {_hdf5_reason(e)}") from None
    cols = df.columns
    nlev = getattr(cols, "nlevels", 1)
    if nlev not in (3, 4):
        raise KeypointsError(
            f"{path}: the table has {nlev} column levels; expected 3 (scorer, bodyparts, coords) "
            "or 4 (scorer, individuals, bodyparts, coords)"
        )
    columns: list[tuple[str | None, str, str]] = []
    for tup in cols:
        if nlev == 3:
            _, bp, coord = tup
            ind = None
        else:
            _, ind, bp, coord = tup
            ind = str(ind)
        if coord not in _COORDS:
            raise KeypointsError(
                f"{path}: column {tup} has coords {coord!r}; expected one of {list(_COORDS)}"
            )
        columns.append((ind, str(bp), str(coord)))
    _check_unique_columns(columns, path, first=1)
    values = df.to_numpy(dtype=np.float64, na_value=np.nan)
    index = tuple(
        "/".join(str(p) for p in i) if isinstance(i, tuple) else str(i) for i in df.index
    )
    rows = tuple(range(1, len(index) + 1))
    return DlcTable(
        source=str(path),
        scorer=str(cols[0][0]) if len(cols) else "",
        columns=tuple(columns),
        values=values,
        index=index,
        labelled=not any(c == "likelihood" for _, _, c in columns),
        frames=frame_numbers(index, rows, path, "row"),
        row_lines=rows,
    )


def choose_individual(table: DlcTable, individual: str | None) -> str | None:
    """The individual to read: `individual` if given (must exist), the only animal if there is one.

    Single-animal files have no individuals; asking for one there is an error. maDLC's "single"
    (unique body parts) counts as an animal only when it is the only individual.
    """
    inds = table.individuals
    if not inds:
        if individual is not None:
            raise KeypointsError(
                f"{table.source}: individual {individual!r} requested, but this is a "
                "single-animal file (no 'individuals' header row)"
            )
        return None
    if individual is not None:
        if individual not in inds:
            raise KeypointsError(
                f"{table.source}: unknown individual {individual!r}; the file has {list(inds)}"
            )
        return individual
    animals = [i for i in inds if i != _UNIQUE_INDIVIDUAL] or list(inds)
    if len(animals) > 1:
        raise KeypointsError(
            f"{table.source}: several individuals {animals}; pass individual= to choose one"
        )
    return animals[0]


def sidecar_path(path: str | Path) -> Path:
    """Where `write_dlc_csv` puts the JSON sidecar of `path`: the same name with suffix .json."""
    return Path(path).with_suffix(".json")


def write_dlc_csv(
    path: str | Path,
    xy: np.ndarray,
    likelihood: np.ndarray,
    bodyparts: Sequence[str],
    scorer: str = DEFAULT_SCORER,
    individuals: Sequence[str] | None = None,
    *,
    fps: float | None = None,
    image_size: tuple[int, int] | None = None,
    meta: dict | None = None,
    decimals: int = 3,
) -> Path:
    """Write keypoints as a DeepLabCut video-analysis CSV (and a JSON sidecar when there is metadata).

    Args:
        path: the CSV to write (parent folders are created).
        xy: image pixel coordinates as DeepLabCut writes them (x right, y DOWN): (T, K, 2) for one
            animal, (T, I, K, 2) when `individuals` is given. NaN is written as an empty cell.
        likelihood: (T, K) or (T, I, K), in [0, 1].
        bodyparts: K body-part names.
        scorer: the scorer (network) name of the first header row.
        individuals: I names for a multi-animal file (header rows scorer / individuals / bodyparts /
            coords), None for a single-animal one.
        fps, image_size, meta: written to the sidecar ``<path without suffix>.json`` as keys "fps",
            "image_size" ([width, height]) and the items of `meta`; no sidecar when all are None.
        decimals: digits after the point for x and y (likelihood gets one more).

    Returns the CSV path.
    """
    path = Path(path)
    xy = np.asarray(xy, dtype=np.float64)
    lik = np.asarray(likelihood, dtype=np.float64)
    bodyparts = [str(b) for b in bodyparts]
    if individuals is None:
        if xy.ndim != 3 or xy.shape[1:] != (len(bodyparts), 2):
            raise ValueError(
                f"write_dlc_csv({path}): xy has shape {xy.shape}; expected (T, {len(bodyparts)}, 2)"
            )
        xy = xy[:, None]
        lik = lik[:, None]
        inds: list[str] | None = None
    else:
        inds = [str(i) for i in individuals]
        if xy.ndim != 4 or xy.shape[1:] != (len(inds), len(bodyparts), 2):
            raise ValueError(
                f"write_dlc_csv({path}): xy has shape {xy.shape}; expected "
                f"(T, {len(inds)}, {len(bodyparts)}, 2)"
            )
    if lik.shape != xy.shape[:-1]:
        raise ValueError(
            f"write_dlc_csv({path}): likelihood has shape {lik.shape}; expected {xy.shape[:-1]}"
        )
    if len(set(bodyparts)) != len(bodyparts):
        raise ValueError(f"write_dlc_csv({path}): body-part names repeat: {bodyparts}")
    n_ind = xy.shape[1]
    header_scorer, header_ind, header_bp, header_coords = ["scorer"], ["individuals"], ["bodyparts"], ["coords"]
    for a in range(n_ind):
        for bp in bodyparts:
            for c in _COORDS:
                header_scorer.append(scorer)
                header_ind.append(inds[a] if inds else "")
                header_bp.append(bp)
                header_coords.append(c)
    fx = f"{{:.{decimals}f}}"
    fl = f"{{:.{decimals + 1}f}}"
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header_scorer)
        if inds is not None:
            w.writerow(header_ind)
        w.writerow(header_bp)
        w.writerow(header_coords)
        for t in range(xy.shape[0]):
            row = [str(t)]
            for a in range(n_ind):
                for k in range(len(bodyparts)):
                    x, y = xy[t, a, k]
                    row.append(fx.format(x) if np.isfinite(x) else "")
                    row.append(fx.format(y) if np.isfinite(y) else "")
                    lv = lik[t, a, k]
                    row.append(fl.format(lv) if np.isfinite(lv) else "")
            w.writerow(row)
    _write_sidecar(path, fps, image_size, meta)
    return path


def _write_sidecar(path: Path, fps: float | None, image_size: tuple[int, int] | None, meta: dict | None) -> None:
    side: dict = {}
    if fps is not None:
        side["fps"] = float(fps)
    if image_size is not None:
        side["image_size"] = [int(image_size[0]), int(image_size[1])]
    if meta:
        side.update(meta)
    if side:
        sidecar_path(path).write_text(json.dumps(side, indent=1, sort_keys=False) + "\n")


def write_labelled_csv(
    path: str | Path,
    xy: np.ndarray,
    bodyparts: Sequence[str],
    images: Sequence[str],
    scorer: str = "labeller",
    *,
    fps: float | None = None,
    image_size: tuple[int, int] | None = None,
    meta: dict | None = None,
    decimals: int = 2,
) -> Path:
    """Write labelled data as DeepLabCut's ``CollectedData_<scorer>.csv`` (coords x, y; one index column).

    `xy` (N, K, 2) image pixels (x right, y down), NaN = not labelled (an empty cell); `images` the
    N image paths (``labeled-data/<video>/img00012.png``); sidecar as in `write_dlc_csv`.
    """
    path = Path(path)
    xy = np.asarray(xy, dtype=np.float64)
    bodyparts = [str(b) for b in bodyparts]
    if xy.ndim != 3 or xy.shape[1:] != (len(bodyparts), 2) or len(images) != xy.shape[0]:
        raise ValueError(
            f"write_labelled_csv({path}): xy has shape {xy.shape} and {len(images)} image names; "
            f"expected (N, {len(bodyparts)}, 2) and N names"
        )
    fx = f"{{:.{decimals}f}}"
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["scorer"] + [scorer] * (2 * len(bodyparts)))
        w.writerow(["bodyparts"] + [bp for bp in bodyparts for _ in range(2)])
        w.writerow(["coords"] + ["x", "y"] * len(bodyparts))
        for name, pts in zip(images, xy):
            w.writerow([str(name)] + [fx.format(v) if np.isfinite(v) else "" for v in pts.ravel()])
    _write_sidecar(path, fps, image_size, meta)
    return path


def read_sidecar(path: str | Path) -> tuple[Path | None, dict]:
    """The JSON sidecar of a keypoint file, if any: ``<stem>.json`` or ``<name>.json`` beside it."""
    path = Path(path)
    for cand in (path.with_suffix(".json"), path.with_name(path.name + ".json")):
        if cand.exists() and cand != path:
            try:
                data = json.loads(cand.read_text())
            except json.JSONDecodeError as e:
                raise KeypointsError(f"{cand}: sidecar of {path.name} is not valid JSON: {e}") from None
            if not isinstance(data, dict):
                raise KeypointsError(f"{cand}: sidecar of {path.name} must hold a JSON object")
            return cand, data
    return None, {}
