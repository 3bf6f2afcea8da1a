"""`Keypoints` and `load_keypoints`: a pose-estimator file -> six cleaned role tracks (paper step 1)."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vian_jax.motion.keypoints.clean import (
    Gap,
    Outlier,
    Swap,
    apply_likelihood_cutoff,
    drop_outliers,
    fix_pair_swaps,
    flip_y,
    interpolate_gaps,
    mask_non_finite,
)
from vian_jax.motion.keypoints.dlc import choose_individual, DlcTable, read_dlc, read_sidecar
from vian_jax.motion.keypoints.errors import KeypointsError, KeypointsWarning
from vian_jax.motion.keypoints import checks
from vian_jax.motion.keypoints.glitches import describe as describe_glitches, find_glitches, Glitch
from vian_jax.motion.keypoints.frames import choose_frames, FrameChoice, parse_frames
from vian_jax.motion.keypoints.mapping import far_side_roles, resolve_mapping, ROLES
from vian_jax.motion.keypoints.nearside import build_far_side

#: Left/right pairs (indices into ROLES) whose labels pose estimators swap: fore and hind feet.
FOOT_PAIRS: tuple[tuple[int, int], ...] = ((2, 3), (4, 5))
#: Frame rates accepted [Hz]: outside, the fps is surely a typo (or milliseconds per frame).
FPS_RANGE: tuple[float, float] = (1.0, 1000.0)
#: Plausible gait (stride) periods of animals [s]: a mouse's fast trot ~0.1 s, an elephant's walk ~2 s.
GAIT_PERIOD_RANGE_S: tuple[float, float] = (0.05, 5.0)


def longest_true_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, stop) of the longest run of True in a 1-D mask (the first one on ties; (0, 0) if none)."""
    best, start = (0, 0), None
    for i, v in enumerate(np.append(np.asarray(mask, bool), False)):
        if v and start is None:
            start = i
        elif not v and start is not None:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    return best

@dataclass(frozen=True)
class Keypoints:
    """Six role tracks (ROLES order) of one animal, cleaned, in pixels with y pointing UP.

    y up: y = y_flip_ref - y_image, where y_flip_ref is the image height when known (argument or
    sidecar), else the largest y of any confident point in the file (then y = 0 is the lowest
    confident point, usually a foot on the ground).
    """

    xy: np.ndarray
    """(T, 6, 2) float64 pixels, x right, y up; NaN where missing after cleaning."""
    likelihood: np.ndarray
    """(T, 6) the pose estimator's likelihood as read (1/0 for labelled data: labelled or not)."""
    fps: float
    source: str
    """The file read."""
    mapping: dict[str, str]
    """role -> body-part name used."""
    image_size: tuple[int, int] | None
    """(width, height) in pixels when known."""
    individual: str | None
    """The animal chosen in a multi-animal file; None for single-animal files."""
    y_flip_ref: float
    """The value y was flipped about (see class docstring); `write_overlay` uses it to flip back."""
    interpolated: np.ndarray
    """(T, 6) bool: points filled by gap interpolation."""
    gaps: tuple[Gap, ...] = ()
    """Runs of missing frames left unfilled (longer than max_gap, or at the clip's ends)."""
    swaps: tuple[Swap, ...] = ()
    """Left/right label swaps that were undone."""
    outliers: tuple[Outlier, ...] = ()
    """Points whose coordinates no image holds (clean.drop_outliers), read as missing."""
    glitches: tuple[Glitch, ...] = ()
    """Frozen points and jumps (`vian_jax.motion.keypoints.glitches`), read as missing; file frame numbers."""
    mapping_name: str = "custom"
    """The built-in mapping used (or "custom")."""
    likelihood_cutoff: float = 0.6
    max_gap: int = 0
    index: tuple[str, ...] = field(default=(), repr=False)
    """The file's row labels (frame numbers or image paths), one per row read."""
    first_frame: int = 0
    """Frame number (in the video) of sample 0: the file's first frame index or image number."""
    in_file: np.ndarray | None = field(default=None, repr=False)
    """(T,) bool: frames with a row in the file; the others (unlabelled images, frames the file
    skips or rows left out by ``skip_bad_rows``) are gaps. None: every frame."""
    labelled: bool = False
    """True for labelled data (CollectedData_*: x, y only)."""
    skipped_lines: tuple[int, ...] = ()
    """Lines of the file left out for a wrong cell count (``skip_bad_rows``)."""
    fps_source: str = "the fps argument"
    """Where the fps came from (the argument or the sidecar file), for messages."""
    frames_how: str = "all"
    """How the frames were chosen: "auto" (the longest stretch showing the gait), "given"
    (``frames=START:STOP``) or "all"."""
    left_out: tuple[str, ...] = ()
    """The file's frames not used, one line per stretch with its reason (frames_how auto or given)."""
    file_frames: tuple[int, int] = (0, 0)
    """The file's first and last frame number (`first_frame` is the first one used)."""
    inferred: tuple[str, ...] = ()
    """Feet built from their near-side partner half a cycle apart (not seen; `nearside`)."""
    inferred_note: str = ""
    """How they were built (period, symmetry), for the report."""
    unread_columns: tuple[str, ...] = ()
    """Columns of a flat table that hold no body-part coordinate."""
    layout: str = "DeepLabCut"
    """The file's layout (DeepLabCut, flat table, or the tool read through movement)."""
    notes: tuple[str, ...] = ()
    """Warnings of the mapping checks (`vian_jax.motion.keypoints.checks`), for the report."""

    @property
    def n_frames(self) -> int:
        return int(self.xy.shape[0])

    @property
    def t(self) -> np.ndarray:
        """(T,) time of each frame since frame `first_frame` [s]."""
        return np.arange(self.n_frames) / self.fps

    def check_gait_period(self, period_s: float) -> None:
        """Raises KeypointsError if a gait period of `period_s` seconds is implausible for an animal
        (outside GAIT_PERIOD_RANGE_S), naming the fps and where it came from."""
        lo, hi = GAIT_PERIOD_RANGE_S
        if not lo <= float(period_s) <= hi:
            raise KeypointsError(
                f"{self.source}: a gait period of {float(period_s):g} s ({float(period_s) * self.fps:.4g} frames) "
                f"at {self.fps:g} fps ({self.fps_source}) is implausible: animals' stride periods are {lo:g} "
                f"to {hi:g} s; check the fps (or the period given)"
            )

    @property
    def missing_fraction(self) -> dict[str, float]:
        """role -> fraction of frames missing after cleaning."""
        miss = ~np.isfinite(self.xy).all(axis=-1)
        return {r: float(miss[:, i].mean()) for i, r in enumerate(ROLES)}

    def role(self, name: str) -> np.ndarray:
        """(T, 2) track of one role."""
        return self.xy[:, ROLES.index(name)]

    def complete_span(self) -> slice:
        """The longest run of frames in which all six roles are present (a slice of frames)."""
        return slice(*longest_true_run(np.isfinite(self.xy).all(axis=(1, 2))))

    def summary(self) -> str:
        """A few lines on what was read and what cleaning did."""
        mf = self.missing_fraction
        n_in = self.n_frames if self.in_file is None else int(self.in_file.sum())
        span = f"frames {self.first_frame}..{self.first_frame + self.n_frames - 1}"
        if self.labelled:
            span += f": {n_in} of {self.n_frames} frames labelled"
        elif n_in < self.n_frames:
            span += f": {n_in} of {self.n_frames} frames in the file"
        lines = [
            f"{self.source}: {self.n_frames} frames ({span}) at {self.fps:g} fps"
            + (f", individual {self.individual}" if self.individual else "")
            + f", mapping {self.mapping_name}" + (f", {self.layout}" if self.layout != "DeepLabCut" else ""),
        ]
        if self.frames_how != "all":
            how = "chosen automatically (animal in view, body axis steady, moving one way)" if self.frames_how == "auto" else "frames=START:STOP"
            lines.append(
                f"  frames used: {self.first_frame}..{self.first_frame + self.n_frames - 1} of the file's "
                f"{self.file_frames[0]}..{self.file_frames[1]}, {how}"
                + ("; left out: " + "; ".join(self.left_out) if self.left_out else "")
            )
        if self.inferred:
            lines.append(f"  {self.inferred_note}")
        if self.unread_columns:
            lines.append("  columns not read (no body-part coordinate): " + ", ".join(self.unread_columns))
        lines += [f"  {n}" for n in self.notes]
        lines += [
            "  missing after cleaning: " + ", ".join(f"{r} {mf[r]:.1%}" for r in ROLES),
            f"  interpolated points: {int(self.interpolated.sum())} (gaps <= {self.max_gap} frames); "
            f"likelihood cutoff {self.likelihood_cutoff:g}",
        ]
        if self.skipped_lines:
            lines.append("  skipped rows (cell count): line " + ", ".join(map(str, self.skipped_lines)))
        if self.outliers:
            shown = ", ".join(str(o) for o in self.outliers[:10]) + (", ..." if len(self.outliers) > 10 else "")
            lines.append(f"  implausible coordinates read as missing ({len(self.outliers)}): {shown}")
        if self.glitches:
            lines.append(f"  tracker glitches read as missing ({len(self.glitches)}): " + describe_glitches(self.glitches))
        if self.gaps:
            lines.append("  unfilled gaps: " + ", ".join(f"{g.role}[{g.start}:{g.stop}]" for g in self.gaps))
        if self.swaps:
            lines.append(
                "  left/right swaps undone: "
                + ", ".join(f"{g.roles[0]}/{g.roles[1]}[{g.start}:{g.stop}]" for g in self.swaps)
            )
        return "\n".join(lines)


def _check_likelihoods(likelihood: np.ndarray, frames: Sequence[int], parts: Sequence[str], src: str) -> None:
    """KeypointsError naming the first likelihood outside [0, 1] (part, frame): the file's columns are
    not DeepLabCut's x, y, likelihood (a likelihood is a probability; missing ones are NaN)."""
    with np.errstate(invalid="ignore"):
        bad = np.argwhere(np.isfinite(likelihood) & ((likelihood < 0) | (likelihood > 1)))
    if len(bad):
        t, k = bad[0]
        raise KeypointsError(
            f"{src}: likelihood {likelihood[t, k]:g} of {parts[k]} at frame {int(frames[t])} is outside [0, 1]"
            f" ({len(bad)} such values); expected DeepLabCut's probabilities in the columns x, y, likelihood"
        )


def load_keypoints(
    path: str | Path,
    mapping: str | Mapping[str, str | Sequence[str]] | None = None,
    *,
    individual: str | None = None,
    fps: float | None = None,
    likelihood_cutoff: float = 0.6,
    max_gap: int = 6,
    image_height: float | None = None,
    fix_swaps: bool = True,
    min_frames: int = 10,
    max_missing: float = 0.5,
    skip_bad_rows: bool = False,
    source_software: str | None = None,
    frames: str | tuple[int | None, int | None] | None = None,
    period: float | None = None,
) -> Keypoints:
    """Read a DeepLabCut file (CSV or H5; single-animal, multi-animal or labelled data) or a flat
    keypoint table (CSV), clean it, keep the frames worth using and check the mapping.

    A mapping may give the near-side feet only (one fore, one hind): the far-side feet are built
    from them half a cycle apart, for symmetric gaits (`Keypoints.inferred`). One body part for two
    roles, head and rump exchanged, and fore and hind exchanged are errors; a left/right swap that
    starts mid-clip is undone with a warning (`vian_jax.motion.keypoints.checks`).

    Rows sit at their frame numbers (the index of a video-analysis file, the number ending a
    labelled image's name); frames between them that the file lacks are gaps (NaN, likelihood 0),
    filled like any gap up to `max_gap`, so that time stays right.

    Args:
        path: the .csv or .h5 file (or, with `source_software`, any file `movement` reads).
        mapping: body parts -> roles: a built-in mapping's name ("vian", "superanimal_quadruped",
            "horse10"), a dict role -> body part (or list of alternates), or None to detect the
            built-in mapping that fits (see `vian_jax.motion.keypoints.mapping`).
        individual: the animal to read from a multi-animal file (required when it has several).
        fps: frame rate; default: the "fps" of the JSON sidecar (``<stem>.json`` or
            ``<name>.json``).
        likelihood_cutoff: points below it are missing (DeepLabCut's own default pcutoff is 0.6).
        max_gap: the longest run of missing frames filled by linear interpolation.
        image_height: the image height used to flip y; default: the sidecar's "image_size" or
            "image_height", else the largest confident y in the file.
        fix_swaps: undo brief left/right label swaps of the fore and of the hind feet
            (`fix_pair_swaps`, at most 2 frames, threshold a tenth of the body length).
        min_frames: fewer frames than this is an error.
        max_missing: a role missing in more than this fraction of frames after cleaning is an error.
        skip_bad_rows: leave out CSV rows whose cell count differs from the header (their frames
            become gaps, and a warning lists their lines); default: such a row is an error.
        source_software: read through the `movement` package (``pip install "vian_jax[formats]"``),
            e.g. "SLEAP", "LightningPose", "DeepLabCut"; default: .slp / .nwb files go there,
            DeepLabCut .csv / .h5 and flat CSV tables are read here (`read_dlc`).
        frames: the frames to use: "START:STOP" (the video's frame numbers, STOP not included),
            "all", or None / "auto": the longest stretch with the animal in view, its body axis
            steady and moving one way (`vian_jax.motion.keypoints.frames`); the report names
            the frames left out and why.
        period: gait period [s] used to build far-side feet a mapping leaves out (near-side-only
            clips, `vian_jax.motion.keypoints.nearside`); default: measured from the near feet.

    Raises:
        KeypointsError: the message names the file and the problem (unknown format, a row of the
            wrong length, frame numbers out of order, duplicated columns, missing body part,
            unknown individual, no or implausible fps, too few frames, a role missing in most frames,
            a mapping the motion contradicts, an asymmetric gait with only the near side mapped).
    """
    path = Path(path)
    src = str(path)
    _check_options(src, likelihood_cutoff, max_gap, image_height)
    table = read_table(path, skip_bad_rows=skip_bad_rows, source_software=source_software)
    ind = choose_individual(table, individual)
    name, chosen = resolve_mapping(
        mapping, table.bodyparts(ind), src, facing=lambda head, rump: _facing_in_file(table, ind, head, rump, likelihood_cutoff)
    )
    side_path, side = read_sidecar(path)
    fps, fps_source = _frame_rate(fps, side_path, side, src)
    image_size = _image_size(side_path, side)

    mapped = np.array([r in chosen for r in ROLES])
    raw_xy, raw_lik, outliers = _read_roles(table, ind, chosen, src)
    xy_raw, lik, in_file = _on_frame_grid(
        table, raw_xy, raw_lik, min_frames=min_frames, max_gap=max_gap, max_missing=max_missing,
    )
    xy = mask_non_finite(apply_likelihood_cutoff(xy_raw, lik, likelihood_cutoff))
    y_ref = _flip_reference(xy, image_height, side, image_size, likelihood_cutoff, src)
    xy, swaps, notes = _undo_swaps(xy, mapped, fix_swaps)
    first, n_grid = int(table.frames[0]), xy.shape[0]
    names = [f"{r} ({chosen.get(r, 'not mapped')})" for r in ROLES]
    xy, glitches = find_glitches(xy, mapped, names, fps, first, max_gap, src)
    xy, filled, _ = interpolate_gaps(xy, max_gap, roles=ROLES)
    xy = flip_y(xy, y_ref)

    choice = choose_frames(xy, mapped, fps, first, parse_frames(frames), src, ROLES)
    sl = slice(choice.start, choice.stop)
    xy, lik, filled, in_file = xy[sl], lik[sl], filled[sl], in_file[sl]
    gaps, swaps = _gaps_and_swaps_kept(xy, mapped, swaps, choice, max_gap)
    _check_frames_used(xy, mapped, chosen, src, min_frames, max_missing, likelihood_cutoff, max_gap, choice, glitches, fps)
    far = far_side_roles(list(chosen))
    xy, inferred_note = _far_side(xy, far, fps, src, period)

    kp = Keypoints(
        xy=xy,
        likelihood=lik,
        fps=fps,
        source=src,
        mapping=chosen,
        image_size=image_size,
        individual=ind,
        y_flip_ref=y_ref,
        interpolated=filled,
        gaps=gaps,
        swaps=swaps,
        outliers=outliers,
        glitches=glitches,
        mapping_name=name,
        likelihood_cutoff=float(likelihood_cutoff),
        max_gap=int(max_gap),
        index=tuple(lab for lab, f in zip(table.index, table.frames) if choice.start <= f - first < choice.stop),
        first_frame=first + choice.start,
        in_file=in_file,
        labelled=table.labelled,
        skipped_lines=table.skipped_lines,
        fps_source=fps_source,
        frames_how=choice.how,
        left_out=choice.left_out,
        file_frames=(first, first + n_grid - 1),
        inferred=far,
        inferred_note=inferred_note,
        unread_columns=table.unread_columns,
        layout=table.layout,
        notes=notes,
    )
    _warn_loaded(src, notes, table.skipped_lines, gaps, max_gap, glitches)
    return kp


def _check_options(src: str, likelihood_cutoff: float, max_gap: int, image_height: float | None) -> None:
    """KeypointsError naming the option of `load_keypoints` that is out of range, before the file is read."""
    if not 0.0 <= likelihood_cutoff <= 1.0:
        raise KeypointsError(f"{src}: likelihood_cutoff={likelihood_cutoff}: expected a likelihood in [0, 1]")
    if int(max_gap) != max_gap or max_gap < 0:
        raise KeypointsError(f"{src}: max_gap={max_gap}: expected a whole number of frames >= 0")
    if image_height is not None and not float(image_height) > 0:
        raise KeypointsError(f"{src}: image_height={image_height}: expected a height > 0 [px]")


def _frame_rate(fps: float | None, side_path: Path | None, side: Mapping, src: str) -> tuple[float, str]:
    """(fps, where it came from): the argument, else the sidecar's "fps"; KeypointsError when there is
    none, it is not a number or it lies outside FPS_RANGE."""
    if fps is None:
        if "fps" not in side:
            where = f"its sidecar {side_path} has no 'fps'" if side_path else "no JSON sidecar found"
            raise KeypointsError(
                f"{src}: frame rate unknown ({where}); pass fps=... (DeepLabCut CSV/H5 files do not store it)"
            )
        fps, fps_source = side["fps"], f"from {side_path}"
    else:
        fps_source = "the fps argument"
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise KeypointsError(f"{src}: fps must be a number, got {fps!r} ({fps_source})") from None
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise KeypointsError(
            f"{src}: fps {fps:g} ({fps_source}) is outside {FPS_RANGE[0]:g} to {FPS_RANGE[1]:g} Hz; "
            "expected the video's frame rate in frames per second"
        )
    return fps, fps_source


def _image_size(side_path: Path | None, side: Mapping) -> tuple[int, int] | None:
    """The sidecar's (width, height) [px], None when it has none; KeypointsError when it is not a pair."""
    if "image_size" not in side:
        return None
    try:
        w, h = side["image_size"]
        return (int(w), int(h))
    except (TypeError, ValueError):
        raise KeypointsError(
            f"{side_path}: 'image_size' must be [width, height], got {side['image_size']!r}"
        ) from None


def _facing_in_file(table: DlcTable, ind: str | None, head: str, rump: str, cutoff: float) -> int | None:
    """+1 where the animal faces right in the file (the head's x above the rump's in most frames where
    both are seen above the likelihood cut-off), -1 left, None where no frame shows both."""
    (hx, hl), (rx, rl) = table.series(ind, head), table.series(ind, rump)
    ok = (hl >= cutoff) & (rl >= cutoff) & np.isfinite(hx[:, 0]) & np.isfinite(rx[:, 0])
    if not ok.any():
        return None
    return 1 if np.median(hx[ok, 0] - rx[ok, 0]) >= 0 else -1


def _read_roles(
    table: DlcTable, ind: str | None, chosen: Mapping[str, str], src: str
) -> tuple[np.ndarray, np.ndarray, tuple[Outlier, ...]]:
    """The file's rows of the six roles (ROLES order; a role the mapping leaves out is NaN): (xy (N, 6, 2)
    with coordinates no image holds read as missing, likelihood (N, 6), those outliers). Likelihoods
    outside [0, 1] are an error."""
    series = [table.series(ind, chosen[r]) if r in chosen else _absent(table) for r in ROLES]
    names = [f"{r} ({chosen.get(r, 'not mapped')})" for r in ROLES]
    raw_lik = np.stack([s[1] for s in series], axis=1)
    _check_likelihoods(raw_lik, table.frames, names, src)
    raw_xy, outliers = drop_outliers(np.stack([s[0] for s in series], axis=1), table.frames, names)
    return raw_xy, raw_lik, outliers


def _flip_reference(
    xy: np.ndarray, image_height: float | None, side: Mapping, image_size: tuple[int, int] | None, cutoff: float, src: str
) -> float:
    """The value y is flipped about: `image_height`, else the sidecar's image height, else the largest
    confident y of `xy` (KeypointsError when no point is confident)."""
    if image_height is None:
        image_height = side.get("image_height", image_size[1] if image_size else None)
    if image_height is not None:
        return float(image_height)
    if not np.isfinite(xy[..., 1]).any():
        raise KeypointsError(
            f"{src}: no point has likelihood >= {cutoff}; nothing to read"
        )
    return float(np.nanmax(xy[..., 1]))


def _undo_swaps(xy: np.ndarray, mapped: np.ndarray, fix_swaps: bool) -> tuple[np.ndarray, tuple[Swap, ...], tuple[str, ...]]:
    """`xy` with lasting and brief left/right swaps of the mapped foot pairs undone, the swaps in order
    (the frames whose labels end up exchanged, one `Swap` per run) and the checks' notes; thresholds a
    fraction of the head-rump length. Lasting swaps are looked for first (`checks.undo_lasting_swaps`),
    so that the flicker repair (`fix_pair_swaps`) cannot take a lasting swap's first frame for a flicker
    and hide where it starts; then the flickers; then lasting swaps again (a flicker next to one hides
    it). Nothing is undone without `fix_swaps` or a head-rump length."""
    notes: tuple[str, ...] = ()
    pairs = tuple(p for p in FOOT_PAIRS if mapped[list(p)].all())
    head_rump = np.linalg.norm(xy[:, 0] - xy[:, 1], axis=-1)
    length = float(np.nanmedian(head_rump)) if np.isfinite(head_rump).any() else 0.0
    if not (fix_swaps and length > 0 and pairs):
        return xy, (), notes
    before = np.array(xy, copy=True)
    min_lasting = checks.SWAP_MIN_FRACTION * length
    xy, first, _ = checks.undo_lasting_swaps(xy, pairs, min_lasting, ROLES)
    xy, _ = fix_pair_swaps(xy, pairs, min_px=0.1 * length, roles=ROLES)
    xy, again, _ = checks.undo_lasting_swaps(xy, pairs, min_lasting, ROLES)
    swaps = _net_swaps(before, xy, pairs)
    lasting = {s.roles for s in first + again}
    notes = tuple(checks.lasting_swap_note([s for s in swaps if s.roles == r], xy.shape[0]) for r in sorted(lasting, key=lambda r: ROLES.index(r[0])))
    return xy, swaps, tuple(n for n in notes if n)


def _net_swaps(before: np.ndarray, after: np.ndarray, pairs: Sequence[tuple[int, int]]) -> tuple[Swap, ...]:
    """The runs of frames where each pair's two points of `after` are those of `before` exchanged."""
    swaps: list[Swap] = []
    for a, b in pairs:
        exchanged = (np.isfinite(before[:, a]).all(-1) | np.isfinite(before[:, b]).all(-1)) & (
            np.all((after[:, a] == before[:, b]) | (np.isnan(after[:, a]) & np.isnan(before[:, b])), axis=-1)
            & np.all((after[:, b] == before[:, a]) | (np.isnan(after[:, b]) & np.isnan(before[:, a])), axis=-1)
        ) & ~np.all((before[:, a] == before[:, b]) | (np.isnan(before[:, a]) & np.isnan(before[:, b])), axis=-1)
        swaps += [Swap((ROLES[a], ROLES[b]), s, e) for s, e in checks._hit_runs(exchanged)]
    return tuple(sorted(swaps, key=lambda g: (g.start, g.roles)))


def _gaps_and_swaps_kept(
    xy: np.ndarray, mapped: np.ndarray, swaps: tuple[Swap, ...], choice: FrameChoice, max_gap: int
) -> tuple[tuple[Gap, ...], tuple[Swap, ...]]:
    """On the frames kept (`xy`, cut to `choice`): the mapped roles' gaps left unfilled, and the swaps
    that overlap those frames, re-indexed from their first frame."""
    _, _, gaps = interpolate_gaps(xy, max_gap, roles=ROLES)
    gaps = tuple(g for g in gaps if mapped[ROLES.index(g.role)])
    swaps = tuple(Swap(g.roles, g.start - choice.start, g.stop - choice.start) for g in swaps
                  if g.stop > choice.start and g.start < choice.stop)
    return gaps, swaps


def _check_frames_used(
    xy: np.ndarray, mapped: np.ndarray, chosen: Mapping[str, str], src: str, min_frames: int, max_missing: float,
    cutoff: float, max_gap: int, choice: FrameChoice, glitches: tuple[Glitch, ...] = (), fps: float = 30.0,
) -> None:
    """KeypointsError when the frames kept are too few, a mapped role is missing in most of them
    (`_check_missing`), or the motion contradicts the mapping (a foot that never stands, head and rump,
    fore and hind: `checks`)."""
    if xy.shape[0] < min_frames:
        raise KeypointsError(
            f"{src}: too few frames: {xy.shape[0]} used (expected at least {min_frames}); left out: "
            + "; ".join(choice.left_out)
        )
    _check_missing(xy, mapped, chosen, src, max_missing, cutoff, max_gap, choice, glitches)
    feet = [k for k in range(2, 6) if mapped[k]]
    checks.check_roles_move_as_named(xy, feet, chosen, src, ROLES, fps)
    checks.check_head_rump(xy, feet, chosen, src)
    checks.check_fore_hind(xy, [ROLES[k] for k in feet], chosen, src, ROLES)


def _far_side(
    xy: np.ndarray, far: tuple[str, ...], fps: float, src: str, period: float | None
) -> tuple[np.ndarray, str]:
    """`xy` with the far-side feet `far` built from their near-side partners (`build_far_side`) and how
    they were built; `xy` and "" when the mapping gives every foot."""
    if not far:
        return xy, ""
    xy, built = build_far_side(xy, far, fps, src, period)
    return xy, built.describe()


def _warn_loaded(
    src: str, notes: tuple[str, ...], skipped_lines: tuple[int, ...], gaps: tuple[Gap, ...], max_gap: int,
    glitches: tuple[Glitch, ...] = (),
) -> None:
    """The `KeypointsWarning`s of a loaded clip, at `load_keypoints`' caller: the mapping checks' notes, the
    tracker glitches read as missing, the rows skipped for their cell count, the gaps left unfilled."""
    for message in notes:
        warnings.warn(f"{src}: {message}", KeypointsWarning, stacklevel=3)
    if glitches:
        warnings.warn(
            f"{src}: {len(glitches)} tracker glitch(es) read as missing (gaps up to {max_gap} frames are filled): "
            + describe_glitches(glitches),
            KeypointsWarning,
            stacklevel=3,
        )
    if skipped_lines:
        warnings.warn(
            f"{src}: skipped {len(skipped_lines)} row(s) whose cell count differs from the header "
            f"(skip_bad_rows), at line {', '.join(map(str, skipped_lines))}; their frames are gaps",
            KeypointsWarning,
            stacklevel=3,
        )
    if gaps:
        warnings.warn(
            f"{src}: {len(gaps)} gap(s) left unfilled (longer than {max_gap} frames or at the clip's "
            "ends): " + ", ".join(f"{g.role}[{g.start}:{g.stop}]" for g in gaps),
            KeypointsWarning,
            stacklevel=3,
        )


def _absent(table: DlcTable) -> tuple[np.ndarray, np.ndarray]:
    """(xy, likelihood) of a role the mapping leaves out: NaN, likelihood 0, on every row."""
    n = table.values.shape[0]
    return np.full((n, 2), np.nan), np.zeros(n)


def _check_missing(
    xy: np.ndarray, mapped: np.ndarray, chosen: Mapping[str, str], src: str, max_missing: float,
    cutoff: float, max_gap: int, choice, glitches: tuple[Glitch, ...] = (),
) -> None:
    """A mapped role missing in more than `max_missing` of the frames used is an error (naming the
    tracker glitches read as missing in it)."""
    miss = ~np.isfinite(xy).all(axis=-1)
    bad = {r: float(miss[:, k].mean()) for k, r in enumerate(ROLES) if mapped[k] and miss[:, k].mean() > max_missing}
    if bad:
        detail = ", ".join(
            f"{r} ({chosen[r]}) missing in {f:.0%} of frames"
            + (f" (tracker glitches read as missing: {describe_glitches(mine)})"
               if (mine := [g for g in glitches if g.role.split(" ")[0] == r]) else "")
            for r, f in bad.items()
        )
        used = "" if choice.how == "auto" else f" of frames {choice.how}"
        raise KeypointsError(
            f"{src}: {detail}{used} after cleaning (likelihood cutoff {cutoff}, gaps up to "
            f"{max_gap} frames filled); expected at most {max_missing:.0%}. Check the mapping, or "
            "lower likelihood_cutoff"
        )


def read_table(path: Path, *, skip_bad_rows: bool = False, source_software: str | None = None) -> DlcTable:
    """The file's table: DeepLabCut files by `read_dlc`, other tools' files through `movement`."""
    from vian_jax.motion.keypoints import movement_io

    software = source_software or movement_io.SOFTWARE_BY_SUFFIX.get(path.suffix.lower())
    if software is None:
        return read_dlc(path, skip_bad_rows=skip_bad_rows)
    return movement_io.read_with_movement(path, software)


def _on_frame_grid(
    table: DlcTable, xy: np.ndarray, lik: np.ndarray, *, min_frames: int, max_gap: int, max_missing: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows (N, 6, 2) / (N, 6) placed at their frame numbers on the span first..last frame.

    Returns (xy (T, 6, 2) NaN where the file has no row, likelihood (T, 6) 0 there, (T,) bool
    in_file). A span that could not be mostly present even after filling gaps of `max_gap` frames
    is an error before any large array is made.
    """
    src, frames = table.source, table.frames
    if frames.size == 0:
        raise KeypointsError(f"{src}: no data rows below the header")
    first, last = int(frames[0]), int(frames[-1])
    span, n = last - first + 1, int(frames.size)
    if span < min_frames:
        raise KeypointsError(f"{src}: too few frames: {span} (expected at least {min_frames})")
    reachable = n * (max_gap + 1)
    if max_missing < 1 and reachable < (1 - max_missing) * span:
        what = "labelled" if table.labelled else "in the file"
        raise KeypointsError(
            f"{src}: only {n} of the {span} frames {first}..{last} are {what}; with gaps up to {max_gap} "
            f"frames filled at most {reachable} can be present, expected at least {1 - max_missing:.0%}: a "
            "gait needs (nearly) consecutive frames (label every frame of a short stretch, or analyse the video)"
        )
    pos = frames - first
    xy_out = np.full((span, *xy.shape[1:]), np.nan)
    lik_out = np.zeros((span, *lik.shape[1:]))
    in_file = np.zeros(span, dtype=bool)
    xy_out[pos], lik_out[pos], in_file[pos] = xy, lik, True
    return xy_out, lik_out, in_file
