"""Film 3D ground truth with a virtual side-view camera and damage it as a pose estimator would.

    python -m vian_jax.examples.damage TAKE.txt --out clip.csv --noise 2 --pan follow --yaw 10
    python -m vian_jax.examples.damage horse_walk --out horse.csv --preset all --seed 3

The source is a dog motion-capture take (``dog_*_joint_pos.txt``, see `vian_jax.examples.mocap`)
or a built-in gait (``horse_walk``, ``dog_trot``: its clean kinematics from
`vian_jax.examples.generate`). The output is what a user brings: a DeepLabCut CSV (video analysis
with likelihoods, or labelled data ``CollectedData``-style when labelling is sparse), its JSON
sidecar (fps, image size, the settings used) and ``<stem>.truth.json``: period, duty factor per foot,
touch-down phases (after FR's, in cycles) and footfall order measured in 3D.

Each step is one seeded, documented setting:

- **Scene** (`scene_from_mocap`, `scene_from_example`): head, rump (pelvis) and the four toes in a
  fixed ground frame (forward along the take's mean heading, left, up) [m]. Mocap takes keep their
  gentle turns; by default the longest steady straight-ish segment is used (`steady_segment`).
  ``fps`` resamples the scene in time (cubic spline) to another frame rate.
- **Camera** (`SideCamera`, `film`): a pinhole camera on the animal's right (walks to the right of
  the image) or left side, optical axis level, ``yaw_deg`` off the perpendicular. ``pan``:
  ``track`` (the camera moves alongside, slower than the animal, which drifts across the frame),
  ``follow`` (a tripod that turns to follow the animal, with a lag: perspective changes as it
  passes), ``fixed`` (a tripod that does not move). Points outside the image get a low likelihood.
- **Damage** (`Damage`, `damage`): Gaussian pixel noise; far-side feet occluded (reported at the
  near-side foot, low likelihood) while they pass behind the near-side leg, plus random short
  occlusions; left/right swaps of a foot pair (high likelihood); sparse labelling: only every k-th
  frame labelled, some of those skipped, written as labelled data whose image names skip frames.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.interpolate
from scipy.ndimage import uniform_filter1d

from vian_jax.examples.generate import BODYPARTS, corrupt, Corruption, gait_kinematics, gait_truth, GAITS
from vian_jax.examples.mocap import FPS, ground_frame, HEAD, load_dog_mocap, mocap_truth, PELVIS
from vian_jax.motion.keypoints.dlc import DEFAULT_SCORER, write_dlc_csv, write_labelled_csv
from vian_jax.motion.keypoints.errors import KeypointsError
from vian_jax.motion.keypoints.mapping import FEET

#: Built-in gaits that can be filmed (their 3D kinematics are generated).
EXAMPLE_SOURCES: tuple[str, ...] = tuple(GAITS)
PANS: tuple[str, ...] = ("track", "follow", "fixed")


# --------------------------------------------------------------------------------------------- #
# Scene


@dataclass(frozen=True)
class Scene:
    """3D positions of the six roles and what is true about their gait."""

    points: np.ndarray
    """(T, 6, 3) ROLES order, (forward, left, up) [m] in a fixed ground frame."""
    fps: float
    truth: dict
    """period_s, duty_factor, phase_offsets (touch-down after FR's, in cycles), footfall_order, ..."""
    source: str
    camera: SideCamera
    """The camera that suits the animal's size (ppm, distance, height)."""


@dataclass(frozen=True)
class SideCamera:
    """A level pinhole camera beside the animal (see the module docstring)."""

    pan: str = "track"
    """"track", "follow" or "fixed"."""
    yaw_deg: float = 0.0
    """The camera looks at the animal from this far off the perpendicular to its path (+: from
    behind, the animal walking away at an angle; -: from ahead)."""
    side: str = "right"
    """Side of the animal the camera stands on: "right" (it walks to the right) or "left"."""
    pixels_per_metre: float = 400.0
    """Image scale at the animal's midline, nearest approach."""
    distance_m: float = 4.0
    """Camera to the path's mean line [m] (follow/fixed: farther if needed, see `max_pan_deg`)."""
    height_m: float = 0.35
    image_size: tuple[int, int] = (1280, 720)
    ground_row: float = 620.0
    """Image row (y down) of the floor under the midline at `distance_m`."""
    cross_px: tuple[float, float] = (300.0, 980.0)
    """track: image column of the body origin in the first and last frame."""
    follow_lag_s: float = 0.3
    """follow: the pan aims at the body origin averaged over this window (a camera operator's lag)."""
    max_pan_deg: float = 35.0
    """follow/fixed: the tripod stands far enough back that the animal stays within this angle."""


def steady_segment(
    markers: np.ndarray, fps: float = FPS, *, min_speed: float = 0.4, max_turn_deg: float = 30.0, max_speed_ratio: float = 1.3
) -> tuple[int, int]:
    """[start, stop) of the longest stretch of a mocap take in which the dog travels steadily.

    The pelvis's horizontal velocity, averaged over 0.5 s, must stay above `min_speed` [m/s]; over
    the stretch its direction stays within a range of 2 * `max_turn_deg` and the fastest speed is
    at most `max_speed_ratio` times the slowest (no stops, sharp turns or gait changes).
    """
    pel = np.asarray(markers, dtype=np.float64)[:, PELVIS][:, [0, 2]]
    w = int(round(0.5 * fps)) | 1
    v = uniform_filter1d(np.gradient(pel, axis=0) * fps, w, axis=0, mode="nearest")
    speed = np.linalg.norm(v, axis=1)
    hd = np.unwrap(np.arctan2(v[:, 0], v[:, 1]))
    turn = math.radians(2 * max_turn_deg)
    best, n = (0, 0), len(speed)
    for a in range(n):
        if speed[a] < min_speed or n - a <= best[1] - best[0]:
            continue
        lo = hi = hd[a]
        slo = shi = speed[a]
        b = a
        while b < n and speed[b] >= min_speed:
            lo, hi, slo, shi = min(lo, hd[b]), max(hi, hd[b]), min(slo, speed[b]), max(shi, speed[b])
            if hi - lo > turn or shi > max_speed_ratio * slo:
                break
            b += 1
        if b - a > best[1] - best[0]:
            best = (a, b)
    return best


def _truth_phases(truth: dict) -> dict:
    """Adds "footfall_beats" (feet striking together joined by "+", as `reference.footfall_order`)."""
    from vian_jax.motion.reference import footfall_order

    off = np.array([truth["phase_offsets"][f] for f in FEET])
    return {**truth, "footfall_beats": list(footfall_order(off))}


def scene_from_mocap(
    markers: np.ndarray, *, frames: tuple[int, int] | None = None, fps: float = FPS, head_marker: int = HEAD, source: str = ""
) -> Scene:
    """A mocap take as a `Scene` (frames: [start, stop); default `steady_segment`); truth by `mocap_truth`."""
    markers = np.asarray(markers, dtype=np.float64)
    a, b = frames if frames is not None else steady_segment(markers, fps)
    if not (0 <= a < b <= markers.shape[0]) or b - a < 10:
        raise KeypointsError(f"{source or 'markers'}: frames {(a, b)} out of range or shorter than 10 (take has {markers.shape[0]})")
    m = markers[a:b]
    truth = mocap_truth(markers, frames=(a, b), fps=fps)
    truth = _truth_phases({"kind": "mocap", "source": source, "fps": fps, **truth})
    return Scene(points=ground_frame(m, head_marker), fps=fps, truth=truth, source=source, camera=SideCamera())


def scene_from_example(name: str) -> Scene:
    """The clean 3D kinematics of built-in gait `name` (``horse_walk`` or ``dog_trot``) as a `Scene`."""
    if name not in GAITS:
        raise KeyError(f"unknown built-in gait {name!r}; expected one of {list(GAITS)}")
    p = GAITS[name]
    world, _, _ = gait_kinematics(p)
    pts = world.copy()
    pts[..., 1] = world[..., 1] * p.facing  # the generator's depth axis -> left
    pts[..., 0] -= pts[0, 1, 0]
    c = p.camera
    cam = SideCamera(
        pixels_per_metre=c.ppm,
        distance_m=c.distance,
        height_m=c.height,
        image_size=c.image_size,
        ground_row=c.ground_v,
        cross_px=(min(c.u_start, c.u_end), max(c.u_start, c.u_end)),
    )
    truth = _truth_phases(gait_truth(p, world.shape[0]))
    return Scene(points=pts, fps=p.fps, truth=truth, source=name, camera=cam)


def load_scene(source: str | Path, *, frames: tuple[int, int] | None = None) -> Scene:
    """A built-in gait name or a mocap take's path -> `Scene`."""
    if str(source) in GAITS:
        if frames is not None:
            raise ValueError(f"{source}: frames= applies to mocap takes only")
        return scene_from_example(str(source))
    path = Path(source)
    return scene_from_mocap(load_dog_mocap(path), frames=frames, source=path.name)


def resample(scene: Scene, fps: float) -> Scene:
    """The scene at another frame rate (cubic spline in time); the truth's frame counts follow."""
    if not fps > 0:
        raise ValueError(f"{scene.source}: fps = {fps}; expected a positive frame rate")
    if fps == scene.fps:
        return scene
    T = scene.points.shape[0]
    t_new = np.arange(0.0, (T - 1) / scene.fps + 1e-9, 1.0 / fps)
    pts = scipy.interpolate.CubicSpline(np.arange(T) / scene.fps, scene.points, axis=0)(t_new)
    truth = {**scene.truth, "fps": fps, "n_frames": len(t_new), "period_frames": scene.truth["period_s"] * fps}
    return dataclasses.replace(scene, points=pts, fps=float(fps), truth=truth)


# --------------------------------------------------------------------------------------------- #
# Camera


def film(scene: Scene, camera: SideCamera) -> tuple[np.ndarray, np.ndarray, dict]:
    """Project a scene: (image xy (T, 6, 2) x right, y DOWN [px], depth from the camera (T, 6) [m], info)."""
    if camera.pan not in PANS:
        raise ValueError(f"pan {camera.pan!r}; expected one of {list(PANS)}")
    if camera.side not in ("right", "left"):
        raise ValueError(f"side {camera.side!r}; expected 'right' or 'left'")
    p = scene.points.copy()
    if camera.side == "left":
        p[..., 1] = -p[..., 1]  # film the mirror image from the right, then mirror the image
    T = p.shape[0]
    W, H = camera.image_size
    cx = W / 2
    origin = 0.5 * (p[:, 0] + p[:, 1])
    lat_mid = origin[:, 1].mean()
    y0 = math.radians(camera.yaw_deg)
    back_dir = np.array([math.sin(y0), math.cos(y0)])
    tt = np.arange(T) / scene.fps
    if camera.pan == "track":
        # Aim point: the origin's linear trend, minus the drift across the frame; the camera a fixed
        # distance back from it.
        a, b = np.polyfit(tt, origin[:, 0], 1)
        u_lin = np.linspace(camera.cross_px[0], camera.cross_px[1], T)
        aim = np.stack([a * tt + b - (u_lin - cx) / camera.pixels_per_metre, np.full(T, lat_mid)], -1)
        dist = camera.distance_m
        pos = aim - dist * back_dir
    else:
        span = origin[:, 0].max() - origin[:, 0].min()
        dist = max(camera.distance_m, 0.5 * span / math.tan(math.radians(camera.max_pan_deg)))
        mid = np.array([0.5 * (origin[:, 0].max() + origin[:, 0].min()), lat_mid])
        pos = np.broadcast_to(mid - dist * back_dir, (T, 2))
        if camera.pan == "follow":
            w = max(1, int(round(camera.follow_lag_s * scene.fps)))
            target = uniform_filter1d(origin[:, :2], w, axis=0, mode="nearest")
            # The operator aims where the animal was half a window ago.
            aim = np.concatenate([np.repeat(target[:1], w // 2, axis=0), target[: T - w // 2]])
        else:
            aim = np.broadcast_to(mid, (T, 2))
    yaw = np.arctan2(aim[:, 0] - pos[:, 0], aim[:, 1] - pos[:, 1])
    f = camera.pixels_per_metre * dist
    fwd_c, lat_c = pos[:, 0], pos[:, 1][:, None]
    rel_f = p[..., 0] - fwd_c[:, None]
    rel_l = p[..., 1] - lat_c
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x_cam = rel_f * c - rel_l * s
    depth = rel_f * s + rel_l * c
    cy = camera.ground_row - camera.pixels_per_metre * camera.height_m
    u = cx + f * x_cam / depth
    v = cy - f * (p[..., 2] - camera.height_m) / depth
    if camera.side == "left":
        u = W - u
    info = {
        "pan": camera.pan,
        "side": camera.side,
        "yaw_deg": camera.yaw_deg,
        "pan_range_deg": [round(float(np.degrees(yaw.min())), 3), round(float(np.degrees(yaw.max())), 3)],
        "camera_distance_m": round(float(dist), 4),
        "focal_px": round(float(f), 3),
    }
    return np.stack([u, v], -1), depth, info


# --------------------------------------------------------------------------------------------- #
# Damage


@dataclass(frozen=True)
class Damage:
    """What goes wrong between the camera and the keypoint file (all off by default; seeded)."""

    noise_px: float = 0.0
    """Standard deviation of Gaussian pixel noise on every point."""
    occlusion_px: float = 0.0
    """A far-side foot within this many pixels (in x) of its near-side partner is occluded: reported
    at the near foot's place with likelihood 0.05-0.45 (0: never)."""
    n_occlusions: int = 0
    """Random short occlusions (any point, mostly feet): wrong position, likelihood 0.02-0.4."""
    max_occlusion: int = 3
    """Longest random occlusion [frames]."""
    n_swaps: int = 0
    """Left/right label swaps of the fore or hind feet (likelihood 0.8-0.97)."""
    max_swap: int = 2
    """Longest swap [frames]."""
    label_every: int = 0
    """0: a video-analysis file (every frame, with likelihoods). k >= 1: labelled data, every k-th
    frame labelled (points below likelihood 0.6 left unlabelled)."""
    skip_fraction: float = 0.0
    """Labelled data: this fraction of the frames to label is skipped as well (blurred frames)."""
    seed: int = 0


@dataclass(frozen=True)
class DamagedClip:
    """A filmed and damaged scene, ready to be written as a keypoint file."""

    xy: np.ndarray
    """(N, 6, 2) image coordinates (y down) [px]; NaN = not labelled."""
    likelihood: np.ndarray
    """(N, 6)."""
    frames: np.ndarray
    """(N,) the video frame of each row (all frames for video analysis; the labelled ones otherwise)."""
    fps: float
    image_size: tuple[int, int]
    labelled: bool
    truth: dict
    settings: dict
    """The camera and damage settings and what they did (occlusions, swaps, skipped frames)."""
    source: str

    def write(self, path: str | Path, scorer: str | None = None) -> Path:
        """Write the CSV, its ``.json`` sidecar (fps, image size, settings) and ``<stem>.truth.json``.

        scorer: the file's scorer; default a DeepLabCut network name, or "labeller" for labelled data.
        """
        path = Path(path)
        meta = {"mapping": "vian", "source": self.source, "damage": self.settings}
        if self.labelled:
            video = path.stem.removeprefix("CollectedData_") or "video"
            images = [f"labeled-data/{video}/img{int(t):05d}.png" for t in self.frames]
            out = write_labelled_csv(path, self.xy, BODYPARTS, images, scorer=scorer or "labeller",
                                     fps=self.fps, image_size=self.image_size, meta=meta)
        else:
            out = write_dlc_csv(path, self.xy, self.likelihood, BODYPARTS, scorer=scorer or DEFAULT_SCORER, fps=self.fps,
                                image_size=self.image_size, meta=meta)
        truth_path(out).write_text(json.dumps(self.truth, indent=1) + "\n")
        return out


def truth_path(path: str | Path) -> Path:
    """Where `DamagedClip.write` puts the ground truth of keypoint file `path`: ``<stem>.truth.json``."""
    return Path(path).with_suffix(".truth.json")


def damage(scene: Scene, camera: SideCamera | None = None, dmg: Damage = Damage(), *, fps: float | None = None) -> DamagedClip:
    """Film `scene` with `camera` (default: the scene's own) at `fps` (default: the scene's) and damage it."""
    if dmg.label_every < 0 or not 0.0 <= dmg.skip_fraction < 1.0:
        raise ValueError(f"label_every = {dmg.label_every}, skip_fraction = {dmg.skip_fraction}; expected >= 0 and in [0, 1)")
    scene = resample(scene, fps) if fps is not None else scene
    camera = camera or scene.camera
    clean, depth, cam_info = film(scene, camera)
    T = clean.shape[0]
    world = np.stack([scene.points[..., 0], depth, scene.points[..., 2]], -1)  # corrupt() reads depth from axis 1
    corr = Corruption(
        noise_px=dmg.noise_px,
        n_occlusions=dmg.n_occlusions,
        max_occlusion=dmg.max_occlusion,
        crossing_px=dmg.occlusion_px,
        n_swaps=dmg.n_swaps,
        max_swap=dmg.max_swap,
        seed=dmg.seed,
    )
    xy, lik, report = corrupt(clean, world, corr)
    W, H = camera.image_size
    outside = (clean[..., 0] < 0) | (clean[..., 0] > W) | (clean[..., 1] < 0) | (clean[..., 1] > H) | (depth <= 0)
    rng = np.random.default_rng([dmg.seed, 1])
    lik[outside] = rng.uniform(0.0, 0.1, int(outside.sum()))
    xy[outside] = np.clip(xy[outside], 0.0, [W, H])
    frames = np.arange(T)
    labelled = dmg.label_every > 0
    if labelled:
        frames = frames[:: dmg.label_every]
        keep = rng.random(len(frames)) >= dmg.skip_fraction
        keep[[0, -1]] = True
        frames = frames[keep]
        xy = np.where((lik >= 0.6)[..., None], xy, np.nan)[frames]
        lik = np.where(np.isfinite(xy[..., 0]), 1.0, 0.0)
    settings = {
        "camera": {**dataclasses.asdict(camera), **cam_info},
        "damage": dataclasses.asdict(dmg),
        "fps": scene.fps,
        "tracking": report,
        "outside_image_fraction": round(float(outside.mean()), 6),
        "labelled_frames": int(len(frames)) if labelled else None,
    }
    truth = {**scene.truth, "fps": scene.fps, "n_frames": T, "image_frames": int(len(frames))}
    return DamagedClip(xy=xy, likelihood=lik, frames=frames, fps=scene.fps, image_size=tuple(camera.image_size),
                       labelled=labelled, truth=truth, settings=settings, source=scene.source)


#: Named settings (camera pan mode and damage) used by the accuracy benchmark; "clean" is the
#: plain projection by a camera moving alongside.
PRESETS: dict[str, tuple[dict, Damage]] = {
    "clean": ({}, Damage()),
    "noise": ({}, Damage(noise_px=2.0)),
    "occlusions": ({}, Damage(noise_px=1.0, occlusion_px=40.0, n_occlusions=12, max_occlusion=4)),
    "swaps": ({}, Damage(noise_px=1.0, n_swaps=6, max_swap=2)),
    "sparse": ({}, Damage(noise_px=1.0, label_every=2, skip_fraction=0.1)),
    "panning": ({"pan": "follow", "yaw_deg": 10.0}, Damage(noise_px=1.0)),
    "all": (
        {"pan": "follow", "yaw_deg": 10.0},
        Damage(noise_px=2.0, occlusion_px=40.0, n_occlusions=12, max_occlusion=4, n_swaps=6, label_every=2, skip_fraction=0.1),
    ),
}


def preset(name: str, scene: Scene, *, seed: int = 0) -> tuple[SideCamera, Damage]:
    """The camera (the scene's, with the preset's pan and yaw) and damage of preset `name`."""
    if name not in PRESETS:
        raise KeyError(f"unknown damage preset {name!r}; expected one of {list(PRESETS)}")
    cam, dmg = PRESETS[name]
    return dataclasses.replace(scene.camera, **cam), dataclasses.replace(dmg, seed=seed)


# --------------------------------------------------------------------------------------------- #
# Command line


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m vian_jax.examples.damage", description=__doc__.split("\n")[0])
    ap.add_argument("source", help=f"a dog_*_joint_pos.txt mocap take, or a built-in gait: {', '.join(EXAMPLE_SOURCES)}")
    ap.add_argument("--out", type=Path, required=True, help="the CSV to write (+ .json sidecar, .truth.json)")
    ap.add_argument("--preset", choices=sorted(PRESETS), help="start from a named setting (options below override it)")
    ap.add_argument("--frames", help="mocap: START:STOP frames to use (default: the longest steady segment)")
    ap.add_argument("--fps", type=float, help="output frame rate (default: the source's)")
    ap.add_argument("--seed", type=int, default=0)
    cam = ap.add_argument_group("camera (SideCamera)")
    cam.add_argument("--pan", choices=PANS)
    cam.add_argument("--yaw", type=float, dest="yaw_deg", help="degrees off the perpendicular")
    cam.add_argument("--side", choices=("right", "left"))
    cam.add_argument("--ppm", type=float, dest="pixels_per_metre")
    cam.add_argument("--distance", type=float, dest="distance_m")
    dm = ap.add_argument_group("damage (Damage)")
    dm.add_argument("--noise", type=float, dest="noise_px", help="pixel noise std [px]")
    dm.add_argument("--occlusion-px", type=float, dest="occlusion_px", help="far-side feet hidden within this x distance")
    dm.add_argument("--occlusions", type=int, dest="n_occlusions", help="random short occlusions")
    dm.add_argument("--swaps", type=int, dest="n_swaps", help="left/right swaps")
    dm.add_argument("--max-swap", type=int, dest="max_swap", help="longest swap [frames]")
    dm.add_argument("--label-every", type=int, dest="label_every", help="labelled data: every k-th frame")
    dm.add_argument("--skip", type=float, dest="skip_fraction", help="labelled data: fraction of those skipped")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: film and damage one source, write the clip, print what was written."""
    args = _parser().parse_args(argv)
    frames = None
    if args.frames:
        try:
            a, b = (int(x) for x in args.frames.split(":"))
        except ValueError:
            raise SystemExit(f"--frames {args.frames!r}: expected START:STOP (integers)") from None
        frames = (a, b)
    try:
        scene = load_scene(args.source, frames=frames)
    except (KeypointsError, KeyError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    camera, dmg = preset(args.preset, scene, seed=args.seed) if args.preset else (scene.camera, Damage(seed=args.seed))
    given = vars(args)
    camera = dataclasses.replace(camera, **{k: given[k] for k in ("pan", "yaw_deg", "side", "pixels_per_metre", "distance_m") if given[k] is not None})
    dmg = dataclasses.replace(dmg, **{f.name: given[f.name] for f in dataclasses.fields(Damage) if f.name in given and given[f.name] is not None})
    clip = damage(scene, camera, dmg, fps=args.fps)
    out = clip.write(args.out)
    t = clip.truth
    print(f"wrote {out}, {out.with_suffix('.json').name} and {truth_path(out).name}: {len(clip.frames)} rows at {clip.fps:g} fps")
    print(f"truth: period {t['period_s']:.3f} s, {t['n_cycles']:.1f} cycles, duty "
          + ", ".join(f"{f} {t['duty_factor'][f]:.2f}" for f in FEET)
          + "; footfall " + " -> ".join(t["footfall_beats"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
