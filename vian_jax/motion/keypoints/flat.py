"""Flat keypoint tables: one header row, a column per body part and coordinate.

Many trackers and hand-made exports write this layout instead of DeepLabCut's header rows:

- ``<part>_x, <part>_y[, <part>_likelihood]`` (also ``_score``, ``_confidence``, ``_p``), e.g.
  ``frame,nose_x,nose_y,nose_likelihood,...``;
- ``<part>.x, <part>.y[, <part>.score]``, SLEAP's CSV export
  (``track,frame_idx,instance.score,nose.x,nose.y,nose.score,...``).

A frame column (`FRAME_COLUMNS`) places the rows in time; without one, row k is frame k. A track
column (`TRACK_COLUMNS`) names the animal of each row: several tracks become individuals
(``individual=`` picks one). A ``video`` column may name one video only. Every other column is
listed in `DlcTable.unread_columns` (and in the load report): nothing is dropped unseen. `read_dlc`
makes the table the same `DlcTable` the DeepLabCut reader gives, so cleaning is the same.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from vian_jax.motion.keypoints.errors import KeypointsError

#: Names of a frame-number column (matched case-insensitively), best first.
FRAME_COLUMNS: tuple[str, ...] = ("frame", "frame_idx", "frame_index", "frame_number", "frames", "frame_id", "index")
#: Names of a track (animal) column.
TRACK_COLUMNS: tuple[str, ...] = ("track", "track_id", "individual", "individuals", "animal", "animal_id", "id")
#: Names of a column naming the video of each row.
VIDEO_COLUMNS: tuple[str, ...] = ("video", "video_path", "filename", "file")
#: Coordinate suffixes: what follows the body part's name after ``_`` or ``.``.
_COORD_WORDS = {"x": "x", "y": "y", "likelihood": "likelihood", "score": "likelihood", "confidence": "likelihood",
                "p": "likelihood", "prob": "likelihood"}
_COORD_RE = re.compile(r"^(?P<part>.+?)[_.](?P<coord>x|y|likelihood|score|confidence|p|prob)$", re.IGNORECASE)
#: Track name given to rows whose track cell is empty (SLEAP writes that for untracked instances).
UNTRACKED = "untracked"


def looks_flat(header: list[str]) -> bool:
    """True if a CSV's first row names at least one body part's x and y columns in a flat layout."""
    coords: dict[str, set[str]] = {}
    for cell in header:
        m = _COORD_RE.match(cell.strip())
        if m:
            coords.setdefault(m.group("part"), set()).add(_COORD_WORDS[m.group("coord").lower()])
    return any({"x", "y"} <= c for c in coords.values())


def _find_column(header: list[str], names: tuple[str, ...]) -> int | None:
    lower = [c.strip().lower() for c in header]
    for n in names:
        if n in lower:
            return lower.index(n)
    return None


def _parse_cell(cell: str, path: Path, line: int, name: str) -> float:
    cell = cell.strip()
    if cell == "" or cell.lower() in ("nan", "na", "none", "null"):
        return math.nan
    try:
        return float(cell)
    except ValueError:
        raise KeypointsError(f"{path}: line {line}, column {name!r}: {cell!r} is not a number") from None


def _body_part_columns(header: list[str], skip: set[int], path: Path) -> tuple[dict[str, dict[str, int]], list[str]]:
    """part -> {coord: column}, in header order, and the names of the columns read as nothing."""
    parts: dict[str, dict[str, int]] = {}
    for j, cell in enumerate(header):
        m = _COORD_RE.match(cell.strip())
        if j in skip or not m:
            continue
        part, coord = m.group("part"), _COORD_WORDS[m.group("coord").lower()]
        if coord in parts.setdefault(part, {}):
            raise KeypointsError(
                f"{path}: columns {parts[part][coord] + 1} and {j + 1} are both {part!r} {coord}; expected each "
                "body part's x, y (and likelihood) once"
            )
        parts[part][coord] = j
    for part, cols in list(parts.items()):
        if not {"x", "y"} <= set(cols):
            del parts[part]  # e.g. SLEAP's instance.score: a score with no coordinates
    used = skip | {j for cols in parts.values() for j in cols.values()}
    unread = [header[j].strip() for j in range(len(header)) if j not in used]
    return parts, unread


def read_flat_csv(path: Path, rows: list[tuple[int, list[str]]]) -> dict:
    """A flat table (see the module docstring) as the fields of a `DlcTable` (all but ``frames``,
    which `read_dlc` checks); `rows` are the file's non-empty (line number, cells), the header first.

    Raises:
        KeypointsError: no body part with x and y columns, a row of the wrong length, a frame
            number that is not a whole number, the same track and frame twice, several videos.
    """
    (_, header), data = rows[0], rows[1:]
    header = [c.strip() for c in header]
    i_frame = _find_column(header, FRAME_COLUMNS)
    i_track = _find_column(header, TRACK_COLUMNS)
    i_video = _find_column(header, VIDEO_COLUMNS)
    special = {i for i in (i_frame, i_track, i_video) if i is not None}
    parts, unread = _body_part_columns(header, special, path)
    if not parts:
        raise KeypointsError(
            f"{path}: unknown format: the first row {header[:4]}... names no body part's x and y; expected a "
            "DeepLabCut CSV (header rows scorer / bodyparts / coords) or a flat table with <part>_x, <part>_y "
            "[, <part>_likelihood] or <part>.x, <part>.y [, <part>.score] columns"
        )
    width = len(header)
    bad = [(n, len(r)) for n, r in data if len(r) != width]
    if bad:
        n, k = bad[0]
        raise KeypointsError(
            f"{path}: line {n} has {k} cells, the header {width}"
            + (f" ({len(bad) - 1} more such rows)" if len(bad) > 1 else "")
            + "; expected one cell per header column"
        )
    if not data:
        raise KeypointsError(f"{path}: no data rows below the header")
    _check_one_video(data, i_video, header, path)
    frames = _row_frames(data, i_frame, header, path)
    tracks = [(r[i_track].strip() or UNTRACKED) if i_track is not None else "" for _, r in data]
    names = list(dict.fromkeys(tracks))
    grid = np.unique(frames)
    pos = np.searchsorted(grid, frames)
    seen: dict[tuple[str, int], int] = {}
    for (n, _), tr, f in zip(data, tracks, frames):
        if (tr, f) in seen:
            who = f" of track {tr!r}" if i_track is not None else ""
            raise KeypointsError(
                f"{path}: lines {seen[(tr, f)]} and {n} are both frame {f}{who}; expected one row per frame"
                + (" and track" if i_track is not None else f" (several animals need a {TRACK_COLUMNS[0]!r} column)")
            )
        seen[(tr, f)] = n
    inds: list[str | None] = list(names) if i_track is not None and len(names) > 1 else [None]
    columns: list[tuple[str | None, str, str]] = []
    sources: list[tuple[str | None, int]] = []
    for ind in inds:
        for part, cols in parts.items():
            for coord in ("x", "y", "likelihood"):
                if coord in cols:
                    columns.append((ind, part, coord))
                    sources.append((ind, cols[coord]))
    values = np.full((grid.size, len(columns)), np.nan)
    for (n, r), tr, p in zip(data, tracks, pos):
        for k, (ind, j) in enumerate(sources):
            if ind is None or ind == tr:
                values[p, k] = _parse_cell(r[j], path, n, header[j])
    line_of = {int(p): n for (n, _), p in zip(data, pos)}
    lines = tuple(line_of[i] for i in range(grid.size))
    index = tuple(str(int(f)) for f in grid)
    return dict(
        source=str(path),
        scorer="",
        columns=tuple(columns),
        values=values,
        index=index,
        labelled=not any(c == "likelihood" for _, _, c in columns),
        row_lines=lines,
        unread_columns=tuple(unread),
        layout="flat table",
    )


def _row_frames(data: list[tuple[int, list[str]]], i_frame: int | None, header: list[str], path: Path) -> np.ndarray:
    """(N,) frame number of each data row: its frame column, else its position."""
    if i_frame is None:
        return np.arange(len(data), dtype=np.int64)
    out = []
    for n, r in data:
        cell = r[i_frame].strip()
        try:
            v = float(cell)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and v == int(v) and v >= 0):
            raise KeypointsError(
                f"{path}: line {n}, column {header[i_frame]!r}: {cell!r} is not a frame number; expected a whole "
                "number >= 0"
            )
        out.append(int(v))
    return np.asarray(out, dtype=np.int64)


def _check_one_video(data: list[tuple[int, list[str]]], i_video: int | None, header: list[str], path: Path) -> None:
    if i_video is None:
        return
    videos = list(dict.fromkeys(r[i_video].strip() for _, r in data if r[i_video].strip()))
    if len(videos) > 1:
        raise KeypointsError(
            f"{path}: column {header[i_video]!r} names {len(videos)} videos ({', '.join(videos[:3])}"
            f"{', ...' if len(videos) > 3 else ''}); one clip is one video: keep that video's rows"
        )


def read_rows(path: Path) -> list[tuple[int, list[str]]]:
    """The CSV's non-empty rows as (line number, cells)."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            numbered = [(reader.line_num, r) for r in reader]
    except UnicodeDecodeError:
        raise KeypointsError(f"{path}: not a text CSV file (expected keypoint coordinates)") from None
    return [(n, r) for n, r in numbered if any(c.strip() for c in r)]
