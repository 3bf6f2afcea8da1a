"""A side-view keypoint track from real dog motion capture (test and evaluation data).

The mocap takes (``dog_*_joint_pos.txt``, Zhang et al. 2018, as redistributed by
google-research/motion_imitation; see docs/data.md) hold 27 markers x (x, y, z)
per frame at 60 fps, metres, Y up. `side_view_track` films one with a virtual camera beside the dog:
head (or neck), pelvis and the four toes are projected onto the dog's sagittal plane (forward = the
horizontal heading of the pelvis over the take, up = Y), converted to pixels by a panning pinhole
camera, and given the tracking errors of a pose estimator (pixel noise, occasional dropped points
with low likelihood). `SideViewTrack.write` saves it with `write_dlc_csv` (+ JSON sidecar with fps),
so that `load_keypoints` reads it like any DeepLabCut file. `mocap_truth` gives the stride period,
duty factors and footfall order measured in 3D, for comparison with what the pipeline finds in 2D.

Marker indices (README): pelvis 0, neck 3, head 4-5, toes 10 (left fore), 15 (right fore),
19 (left hind), 23 (right hind). With Y up and the dog walking along +Z the "left" markers lie at
+X, i.e. on the dog's left in a right-handed frame, so left/right are taken as named.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vian_jax.examples.generate import BODYPARTS, Camera, corrupt, Corruption, project
from vian_jax.motion.keypoints.dlc import DEFAULT_SCORER, write_dlc_csv
from vian_jax.motion.keypoints.errors import KeypointsError
from vian_jax.motion.keypoints.mapping import FEET, ROLES

FPS = 60.0
N_MARKERS = 27
PELVIS, NECK, HEAD, HEAD_END = 0, 3, 4, 5
#: Toe marker per foot, in the robot's order.
TOE_MARKERS: dict[str, int] = {"FR": 15, "FL": 10, "RR": 23, "RL": 19}


def load_dog_mocap(path: str | Path) -> np.ndarray:
    """Read a ``dog_*_joint_pos.txt`` take: (T, 27, 3) marker positions [m], Y up, 60 fps."""
    path = Path(path)
    if not path.exists():
        raise KeypointsError(f"{path}: no such mocap file")
    rows = []
    for i, line in enumerate(path.read_text().splitlines()):
        cells = [c for c in line.replace("\t", "").split(",") if c.strip()]
        if not cells:
            continue
        if len(cells) != 3 * N_MARKERS:
            raise KeypointsError(
                f"{path}: line {i + 1} has {len(cells)} numbers; expected {3 * N_MARKERS} (27 markers x, y, z)"
            )
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise KeypointsError(f"{path}: line {i + 1} holds a value that is not a number") from None
    if not rows:
        raise KeypointsError(f"{path}: no frames")
    return np.asarray(rows).reshape(-1, N_MARKERS, 3)


def heading(markers: np.ndarray) -> np.ndarray:
    """Unit horizontal (x, 0, z) direction of the pelvis's displacement over the take."""
    d = markers[-1, PELVIS] - markers[0, PELVIS]
    d = np.array([d[0], 0.0, d[2]])
    norm = np.linalg.norm(d)
    if norm < 0.2:
        raise KeypointsError(
            f"the pelvis moves only {norm:.2f} m over the take; choose frames where the dog travels"
        )
    return d / norm


def sagittal(markers: np.ndarray, head_marker: int = HEAD) -> np.ndarray:
    """(T, 6, 3) positions in ROLES order as (forward, lateral-left, up) [m].

    forward along `heading`, up = Y, lateral-left = up x forward, all relative to the first frame's
    pelvis (lateral relative to the pelvis of each frame, so that the feet's depth is their
    distance from the midline).
    """
    g = ground_frame(markers, head_marker)
    g[..., 1] -= g[:, 1:2, 1]
    return g


def ground_frame(markers: np.ndarray, head_marker: int = HEAD) -> np.ndarray:
    """(T, 6, 3) positions in ROLES order as (forward, lateral-left, up) [m] in a fixed frame.

    forward along `heading`, up = Y, lateral-left = up x forward, relative to the first frame's
    pelvis on the floor: a turning dog's path curves in this frame.
    """
    h = heading(markers)
    up = np.array([0.0, 1.0, 0.0])
    left = np.cross(up, h)
    idx = [head_marker, PELVIS] + [TOE_MARKERS[f] for f in FEET]
    p = markers[:, idx] - markers[0, PELVIS] * np.array([1.0, 0.0, 1.0])
    return np.stack([p @ h, p @ left, p[..., 1]], axis=-1)


@dataclass(frozen=True)
class SideViewTrack:
    """A 2D keypoint track of a mocap take as a side-view camera would see it."""

    xy: np.ndarray
    """(T, 6, 2) image coordinates, x right, y DOWN (as DeepLabCut writes) [px]; ROLES order."""
    likelihood: np.ndarray
    """(T, 6)."""
    clean_xy: np.ndarray
    """(T, 6, 2) the same before noise and dropped points."""
    fps: float
    image_size: tuple[int, int]
    pixels_per_metre: float
    heading: np.ndarray
    """(3,) unit forward direction in the mocap frame."""
    frames: tuple[int, int]
    """[start, stop) of the take's frames used."""
    source: str
    dropped: tuple[dict, ...]
    """Dropped points: {"role", "start", "stop"}."""
    bodyparts: tuple[str, ...] = BODYPARTS

    def write(self, path: str | Path, scorer: str = DEFAULT_SCORER) -> Path:
        """Write as a DeepLabCut CSV (+ ``.json`` sidecar with fps, image size and provenance)."""
        return write_dlc_csv(
            path,
            self.xy,
            self.likelihood,
            self.bodyparts,
            scorer=scorer,
            fps=self.fps,
            image_size=self.image_size,
            meta={
                "source": self.source,
                "frames": list(self.frames),
                "pixels_per_metre": self.pixels_per_metre,
                "mapping": "vian",
            },
        )


def side_view_track(
    markers: np.ndarray,
    *,
    frames: tuple[int, int] | None = None,
    fps: float = FPS,
    head_marker: int = HEAD,
    pixels_per_metre: float = 400.0,
    image_size: tuple[int, int] = (1280, 720),
    camera_distance_m: float = 4.0,
    camera_height_m: float = 0.35,
    ground_row: float = 620.0,
    cross_px: tuple[float, float] = (300.0, 980.0),
    noise_px: float = 1.0,
    drop_rate: float = 0.01,
    seed: int = 0,
    source: str = "",
) -> SideViewTrack:
    """Film a mocap take from the dog's right side (it walks to the right of the image).

    Args:
        markers: (T, 27, 3) from `load_dog_mocap`.
        frames: [start, stop) to use (a steady, straight segment); default all.
        head_marker: 4 (head, default), 5 (head end) or 3 (neck) for the head role.
        pixels_per_metre: image scale at the dog's midline.
        camera_distance_m, camera_height_m, ground_row: the pinhole camera (distance to the
            midline, height above the floor, image row of the floor under the midline).
        cross_px: image column of the body origin in the first and last frame (the camera pans
            more slowly than the dog walks).
        noise_px: standard deviation of the pixel noise.
        drop_rate: dropped-point events per point and frame (1-3 frames each, low likelihood).
        seed: for the noise and drops.
        source: the take's file name, recorded in the sidecar.
    """
    markers = np.asarray(markers, dtype=np.float64)
    if markers.ndim != 3 or markers.shape[1:] != (N_MARKERS, 3):
        raise KeypointsError(f"{source or 'markers'}: shape {markers.shape}; expected (T, 27, 3)")
    a, b = frames if frames is not None else (0, markers.shape[0])
    if not (0 <= a < b <= markers.shape[0]) or b - a < 10:
        raise KeypointsError(
            f"{source or 'markers'}: frames {frames} out of range or shorter than 10 (take has {markers.shape[0]})"
        )
    m = markers[a:b]
    world = sagittal(m, head_marker)
    cam = Camera(
        image_size=image_size,
        ppm=pixels_per_metre,
        distance=camera_distance_m,
        height=camera_height_m,
        ground_v=ground_row,
        u_start=cross_px[0],
        u_end=cross_px[1],
    )
    clean = project(world, cam, 1, fps)
    n = b - a
    corr = Corruption(
        noise_px=noise_px, n_occlusions=int(round(drop_rate * n * len(ROLES))), max_occlusion=3, crossing_px=0.0, n_swaps=0, seed=seed
    )
    xy, lik, report = corrupt(clean, world, corr)
    return SideViewTrack(
        xy=xy,
        likelihood=lik,
        clean_xy=clean,
        fps=fps,
        image_size=tuple(image_size),
        pixels_per_metre=pixels_per_metre,
        heading=heading(m),
        frames=(a, b),
        source=source,
        dropped=tuple(report["occlusions"]),
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _mean_stride(intervals: np.ndarray) -> float:
    """Mean touchdown-to-touchdown interval, leaving out those over 1.5x the median (a missed touchdown)."""
    return float(intervals[intervals <= 1.5 * np.median(intervals)].mean())


def mocap_truth(
    markers: np.ndarray, *, frames: tuple[int, int] | None = None, fps: float = FPS, stance_speed: float = 0.3
) -> dict:
    """Stride period, duty factors, phase offsets and footfall order measured from the 3D toes.

    A toe is in stance while its speed along the heading is below `stance_speed` times the pelvis's
    mean speed (stance feet stand still; swing feet move faster than the body); period, duty factors
    and phase offsets (touchdown after FR's, in cycles) from these stance masks by `stance_figures`,
    the period cross-checked by the toe heights' autocorrelation (summed over feet).

    Returns a dict: period_s, period_frames, period_autocorr_s, stride_frequency_hz, speed_m_s,
    duty_factor, phase_offsets, footfall_order (starting at FR), n_cycles, stride_cv (std / mean of
    every foot's touchdown-to-touchdown intervals: the stride-to-stride variation),
    touchdown_frames (per foot, relative to the first frame used), frames.
    """
    markers = np.asarray(markers, dtype=np.float64)
    a, b = frames if frames is not None else (0, markers.shape[0])
    m = markers[a:b]
    h = heading(m)
    pel = m[:, PELVIS] @ h
    speed = float((pel[-1] - pel[0]) / ((len(pel) - 1) / fps))
    stance = {}
    for f in FEET:
        v = np.gradient(m[:, TOE_MARKERS[f]] @ h) * fps
        stance[f] = np.abs(v) < stance_speed * abs(speed)
    g = stance_figures(stance)
    period_frames = g["period_frames"]
    ac = 0.0
    for f in FEET:
        z = m[:, TOE_MARKERS[f], 1] - m[:, TOE_MARKERS[f], 1].mean()
        ac = ac + np.correlate(z, z, "full")[len(z) - 1 :]
    lo = int(0.5 * period_frames)
    hi = min(int(1.5 * period_frames) + 1, len(ac) - 1)
    k = lo + int(np.argmax(ac[lo:hi])) if hi > lo else int(round(period_frames))
    offsets = g["phase_offsets"]
    order = sorted(FEET, key=lambda f: offsets[f])
    return {
        "period_s": period_frames / fps,
        "period_frames": period_frames,
        "period_autocorr_s": k / fps,
        "stride_frequency_hz": fps / period_frames,
        "speed_m_s": speed,
        "duty_factor": g["duty_factor"],
        "phase_offsets": offsets,
        "footfall_order": order,
        "n_cycles": len(m) / period_frames,
        "stride_cv": g["stride_cv"],
        "touchdown_frames": g["touchdown_frames"],
        "frames": [a, b],
    }


def stance_figures(stance: dict[str, np.ndarray]) -> dict:
    """Period, duty factors and touch-down phases from each foot's stance mask (T,) over a take.

    Stance runs shorter than 3 frames are dropped; touchdowns are the starts of the others (not at
    frame 0). Period: the mean over feet of the mean interval between a foot's touchdowns (intervals
    over 1.5x the median, a missed touchdown, left out). Duty factor: stance fraction between a
    foot's first and last touchdown. Phase offsets: touchdown of each foot after FR's, in cycles
    (circular mean over FR's strides). Returns period_frames, duty_factor, phase_offsets, stride_cv,
    touchdown_frames.
    """
    clean, touchdowns = {}, {}
    for f in FEET:
        runs = [(s, e) for s, e in _runs(np.asarray(stance[f], bool)) if e - s >= 3]
        clean[f] = np.zeros(len(stance[f]), bool)
        for s, e in runs:
            clean[f][s:e] = True
        touchdowns[f] = np.array([s for s, _ in runs if s > 0], dtype=float)
    intervals = [_mean_stride(np.diff(touchdowns[f])) for f in FEET if len(touchdowns[f]) >= 2]
    if not intervals:
        raise KeypointsError("fewer than two touchdowns per foot; choose a longer walking segment")
    period_frames = float(np.mean(intervals))
    duty, offsets = {}, {}
    for f in FEET:
        s, e = (int(touchdowns[f][0]), int(touchdowns[f][-1])) if len(touchdowns[f]) >= 2 else (0, len(clean[f]))
        duty[f] = float(clean[f][s:e].mean())
        ph = []
        for t0 in touchdowns["FR"]:
            later = touchdowns[f][touchdowns[f] >= t0 - 1e-9]
            if len(later):
                ph.append(((later[0] - t0) / period_frames) % 1.0)
        ang = np.angle(np.mean(np.exp(2j * np.pi * np.array(ph)))) if ph else np.nan
        offsets[f] = float((ang / (2 * np.pi)) % 1.0) if ph else float("nan")
    offsets["FR"] = 0.0
    steps = np.concatenate([np.diff(touchdowns[f]) for f in FEET if len(touchdowns[f]) >= 2])
    return {
        "period_frames": period_frames,
        "duty_factor": duty,
        "phase_offsets": offsets,
        "stride_cv": float(steps.std() / steps.mean()),
        "touchdown_frames": {f: touchdowns[f].astype(int).tolist() for f in FEET},
    }
