"""Generate the built-in example clips: side-view keypoint tracks as DeepLabCut would write them.

    python -m vian_jax.examples.generate [--out DIR]

writes ``horse_walk``, ``dog_trot`` and ``backflip`` (.csv + .json sidecar) to DIR (default: the
package's ``examples/data``, the shipped files). Output is deterministic (fixed seeds).

Each clip is made in three steps:

1. **Kinematics** in metres, in the animal's sagittal plane (forward s, up z) plus a lateral offset
   for the left and right feet. Gaits: every foot repeats stance (fixed on the ground) and swing (a
   smooth arc forward by one stride length) with its duty factor and phase offset; the trunk moves
   forward at stride length / period with two small vertical oscillations per stride, the head
   nods. Backflip: a scripted body trajectory (stand, crouch, push-off, ballistic flight with a full
   backward turn, landing) with the feet on the ground or tucked to the body.
2. **Camera**: a pinhole camera beside the animal, panning more slowly than the animal walks so that
   it crosses the frame (a trend in image x); far-side feet are slightly smaller and higher in the
   image (perspective).
3. **Tracking errors** of a pose estimator: Gaussian pixel noise; likelihoods near 1; occluded
   points (a far-side foot passing behind the near-side leg, plus random short occlusions) with low
   likelihood and a wrong position; an occasional left/right label swap of a pair of feet for one or
   two frames with high likelihood.

Biomechanics (parameters chosen inside the ranges these sources report):

- Horse walk: a four-beat lateral-sequence walk, footfalls LH, LF, RH, RF a quarter cycle apart
  (Hildebrand 1965, Science 150:701; Hildebrand 1989, BioScience 39:766); duty factor about 0.6-0.65
  and stride frequency just under 1 Hz at an ordinary walk (Robilliard, Pfau & Wilson 2007, J Exp
  Biol 210:187); stride length about 1.6-1.8 m for riding horses (Clayton 2004, The Dynamic Horse).
  Head and trunk move up and down twice per stride (Buchner et al. 1996, Equine Vet J 28:71).
- Dog trot: diagonal pairs FR+RL and FL+RR in phase, half a cycle apart, duty factor below 0.5
  (Hildebrand 1968, J Mammal 49:189; Maes et al. 2008, J Exp Biol 211:138, Belgian Malinois);
  stride frequency about 2-3 Hz for a ~25 kg dog (Heglund, Taylor & McMahon 1974, Science 186:1112;
  Heglund & Taylor 1988, J Exp Biol 138:301); stride length about 1 m.
- Backflip: a countermovement crouch, then take-off by hind-limb extension after the forelimbs
  leave the ground, as in a dog's standing jump (Alexander 1974, J Zool 173:549); flight is
  ballistic (g = 9.81 m/s^2) and the full turn happens in it at a constant rate (angular momentum
  is conserved in the air); landing on the hind feet first.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vian_jax.examples import DATA_DIR, NAMES
from vian_jax.motion.keypoints.dlc import write_dlc_csv
from vian_jax.motion.keypoints.mapping import BUILTIN_MAPPINGS, FEET, ROLES

G = 9.81
#: Body-part names of the examples (the "vian" mapping), in ROLES order.
BODYPARTS: tuple[str, ...] = tuple(BUILTIN_MAPPINGS["vian"][r][0] for r in ROLES)
SOURCES = {
    "horse_walk": [
        "Hildebrand M (1965) Symmetrical gaits of horses. Science 150:701-708",
        "Hildebrand M (1989) The quadrupedal gaits of vertebrates. BioScience 39:766-775",
        "Robilliard JJ, Pfau T, Wilson AM (2007) Gait characterisation and classification in horses. J Exp Biol 210:187-197",
        "Clayton HM (2004) The Dynamic Horse. Sport Horse Publications",
        "Buchner HHF et al. (1996) Head and trunk movement adaptations in horses with experimentally induced fore- or hindlimb lameness. Equine Vet J 28:71-76",
    ],
    "dog_trot": [
        "Hildebrand M (1968) Symmetrical gaits of dogs in relation to body build. J Morphol 124:353-360",
        "Maes LD et al. (2008) Steady locomotion in dogs: temporal and associated spatial coordination patterns and the effect of speed. J Exp Biol 211:138-149",
        "Heglund NC, Taylor CR, McMahon TA (1974) Scaling stride frequency and gait to animal size: mice to horses. Science 186:1112-1113",
        "Heglund NC, Taylor CR (1988) Speed, stride frequency and energy cost per stride. J Exp Biol 138:301-318",
    ],
    "backflip": [
        "Alexander RMcN (1974) The mechanics of jumping by a dog (Canis familiaris). J Zool 173:549-573",
    ],
}


@dataclass(frozen=True)
class Camera:
    """Pinhole camera at lateral distance `distance` from the animal's midline, optical axis level."""

    image_size: tuple[int, int]
    ppm: float
    """Pixels per metre at the midline (focal length / distance)."""
    distance: float
    """Camera to midline [m]."""
    height: float
    """Camera height above the ground [m]."""
    ground_v: float
    """Image row (y down) of the ground under the midline [px]."""
    u_start: float
    """Image column of the body origin in the first frame."""
    u_end: float
    """... and in the last frame (the camera pans; the animal drifts from u_start to u_end)."""


@dataclass(frozen=True)
class Corruption:
    """What the simulated pose estimator gets wrong."""

    noise_px: float = 1.2
    n_occlusions: int = 8
    max_occlusion: int = 5
    """Longest random occlusion [frames] (keep <= load_keypoints' max_gap so the clip is complete)."""
    crossing_px: float = 10.0
    """A far-side foot within this many pixels (in x) of its near-side partner is occluded."""
    n_swaps: int = 3
    max_swap: int = 2
    """Longest left/right swap [frames] (`load_keypoints` undoes swaps of up to 2 frames)."""
    seed: int = 0


@dataclass(frozen=True)
class GaitParams:
    """A periodic gait (feet in ROLES order FR, FL, RR, RL)."""

    name: str
    animal: str
    gait: str
    fps: float
    duration_s: float
    period_s: float
    stride_length_m: float
    duty_factor: tuple[float, float, float, float]
    phase_offsets: tuple[float, float, float, float]
    """Touchdown of each foot after FR's, in cycles."""
    swing_height_m: tuple[float, float, float, float]
    body_length_m: float
    """Head-rump distance."""
    head_height_m: float
    rump_height_m: float
    fore_x_m: float
    """Forward position of the fore feet's mid-stance relative to the body origin."""
    hind_x_m: float
    foot_half_width_m: float
    """Lateral offset of the feet from the midline."""
    trunk_bob_m: float
    """Amplitude of the trunk's vertical oscillation (twice per stride)."""
    head_nod_m: float
    """Amplitude of the head's extra vertical oscillation (twice per stride)."""
    surge_m: float
    """Amplitude of the trunk's fore-aft oscillation about constant speed (twice per stride)."""
    facing: int
    """+1: walks to the right of the image; -1: to the left."""
    camera: Camera
    corruption: Corruption
    start_phase: float = 0.1
    """FR's phase in the first frame, in cycles."""


@dataclass(frozen=True)
class BackflipParams:
    """A standing backflip of a medium dog, scripted in time (seconds)."""

    name: str = "backflip"
    animal: str = "dog"
    fps: float = 60.0
    duration_s: float = 3.0
    body_length_m: float = 0.6
    stand_height_m: float = 0.50
    """Body-origin height when standing."""
    stand_beta: float = 0.06
    crouch_start: float = 0.45
    front_liftoff: float = 0.85
    crouch_height_m: float = 0.36
    crouch_beta: float = 0.20
    takeoff: float = 1.15
    takeoff_beta: float = 1.10
    flight_time_s: float = 0.68
    landing_beta_extra: float = 0.45
    """beta at hind touchdown minus 2 pi (head still up after the turn)."""
    flight_vx_m_s: float = -0.35
    """Horizontal velocity in the air (negative: backwards)."""
    front_touchdown: float = 2.0
    absorb_height_m: float = 0.40
    stand_again: float = 2.6
    shoulder: tuple[float, float] = (0.17, -0.08)
    """Fore-limb attachment in the body frame (forward, up) [m]."""
    hip: tuple[float, float] = (-0.20, -0.06)
    fore_leg_m: float = 0.42
    hind_leg_m: float = 0.44
    tuck_fore: tuple[float, float] = (0.10, -0.20)
    """Fore foot relative to the shoulder in the body frame, tucked in the air."""
    tuck_hind: tuple[float, float] = (-0.06, -0.22)
    left_stagger_m: float = 0.03
    """Left feet stand this far ahead of the right ones (so the pairs do not overlap exactly)."""
    foot_half_width_m: float = 0.07
    facing: int = 1
    camera: Camera = field(
        default_factory=lambda: Camera(
            image_size=(960, 720), ppm=400.0, distance=4.0, height=0.6, ground_v=660.0, u_start=500.0, u_end=430.0
        )
    )
    corruption: Corruption = field(
        default_factory=lambda: Corruption(noise_px=1.2, n_occlusions=10, max_occlusion=4, crossing_px=0.0, n_swaps=0, seed=3)
    )


GAITS: dict[str, GaitParams] = {
    "horse_walk": GaitParams(
        name="horse_walk",
        animal="horse",
        gait="lateral-sequence walk",
        fps=30.0,
        duration_s=6.0,
        period_s=1.05,
        stride_length_m=1.65,
        duty_factor=(0.64, 0.64, 0.62, 0.62),
        # LH, LF, RH, RF a quarter cycle apart -> relative to FR (= RF): FL +0.5, RR +0.75, RL +0.25.
        phase_offsets=(0.0, 0.5, 0.75, 0.25),
        swing_height_m=(0.12, 0.12, 0.10, 0.10),
        body_length_m=1.6,
        head_height_m=1.45,
        rump_height_m=1.40,
        fore_x_m=0.45,
        hind_x_m=-0.55,
        foot_half_width_m=0.22,
        trunk_bob_m=0.02,
        head_nod_m=0.04,
        surge_m=0.015,
        facing=1,
        camera=Camera(image_size=(1280, 720), ppm=250.0, distance=12.0, height=1.2, ground_v=660.0, u_start=330.0, u_end=960.0),
        corruption=Corruption(noise_px=1.2, n_occlusions=8, max_occlusion=3, crossing_px=10.0, n_swaps=3, seed=1),
    ),
    "dog_trot": GaitParams(
        name="dog_trot",
        animal="dog",
        gait="trot",
        fps=60.0,
        duration_s=4.0,
        period_s=0.42,
        stride_length_m=1.0,
        duty_factor=(0.46, 0.46, 0.44, 0.44),
        phase_offsets=(0.0, 0.5, 0.5, 0.0),
        swing_height_m=(0.08, 0.08, 0.07, 0.07),
        body_length_m=0.6,
        head_height_m=0.55,
        rump_height_m=0.50,
        fore_x_m=0.17,
        hind_x_m=-0.20,
        foot_half_width_m=0.08,
        trunk_bob_m=0.015,
        head_nod_m=0.01,
        surge_m=0.008,
        facing=-1,
        camera=Camera(image_size=(1280, 720), ppm=500.0, distance=4.0, height=0.4, ground_v=600.0, u_start=1000.0, u_end=290.0),
        corruption=Corruption(noise_px=1.2, n_occlusions=10, max_occlusion=4, crossing_px=12.0, n_swaps=3, seed=2),
    ),
}
BACKFLIP = BackflipParams()


@dataclass(frozen=True)
class Clip:
    """A generated clip before it is written: clean kinematics, the camera's view and the tracking."""

    name: str
    fps: float
    image_size: tuple[int, int]
    world: np.ndarray
    """(T, 6, 3) clean positions [m]: forward s (along the animal's heading), lateral depth away
    from the camera, height z."""
    clean_px: np.ndarray
    """(T, 6, 2) clean image coordinates (x right, y down) [px]."""
    xy_px: np.ndarray
    """(T, 6, 2) what the pose estimator reports (y down) [px]."""
    likelihood: np.ndarray
    """(T, 6)."""
    contact: np.ndarray
    """(T, 4) bool, feet FR, FL, RR, RL on the ground."""
    beta: np.ndarray
    """(T,) true body angle (head over rump) in the animal's sagittal plane, unwrapped [rad]."""
    truth: dict


# --------------------------------------------------------------------------------------------- #
# Kinematics


def _swing_forward(sig: np.ndarray) -> np.ndarray:
    """Fraction of the stride covered at swing fraction sig: smooth, zero velocity at both ends."""
    return sig - np.sin(2 * np.pi * sig) / (2 * np.pi)


def _swing_height(sig: np.ndarray) -> np.ndarray:
    """Foot height profile in swing (peak 1 a little before mid-swing, zero slope at the ends)."""
    s = np.clip(sig, 0.0, 1.0) ** 0.85
    return 16.0 * s**2 * (1.0 - s) ** 2


def gait_kinematics(p: GaitParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clean world positions (T, 6, 3) = (forward s, depth, z), contact (T, 4) and beta (T,)."""
    n = int(round(p.duration_s * p.fps))
    t = np.arange(n) / p.fps
    T, L = p.period_s, p.stride_length_m
    v = L / T
    w2 = 4 * np.pi * t / T
    s_o = v * t + p.surge_m * np.sin(w2)
    world = np.zeros((n, 6, 3))
    contact = np.zeros((n, 4), dtype=bool)
    z_bob = p.trunk_bob_m * np.cos(w2)
    world[:, 0] = np.stack([s_o + p.body_length_m / 2, np.zeros(n), p.head_height_m + z_bob + p.head_nod_m * np.cos(w2 + 0.8)], -1)
    world[:, 1] = np.stack([s_o - p.body_length_m / 2, np.zeros(n), p.rump_height_m + z_bob * 0.8], -1)
    # Left feet are at +half width (away from the camera when facing right), right feet nearer.
    lateral = {"FR": -1.0, "FL": 1.0, "RR": -1.0, "RL": 1.0}
    for i, foot in enumerate(FEET):
        d, off = p.duty_factor[i], p.phase_offsets[i]
        neutral = p.fore_x_m if foot[0] == "F" else p.hind_x_m
        c = t / T + p.start_phase - off
        k = np.floor(c)
        ph = c - k
        s_land = L * (k - p.start_phase + off) + neutral + L * d / 2
        stance = ph < d
        sig = np.where(stance, 0.0, (ph - d) / (1 - d))
        s = s_land + L * np.where(stance, 0.0, _swing_forward(sig))
        z = np.where(stance, 0.0, p.swing_height_m[i] * _swing_height(sig))
        world[:, 2 + i] = np.stack([s, np.full(n, lateral[foot] * p.foot_half_width_m * p.facing), z], -1)
        contact[:, i] = stance
    beta = np.arctan2(world[:, 0, 2] - world[:, 1, 2], world[:, 0, 0] - world[:, 1, 0])
    return world, contact, beta


def _hermite(t: np.ndarray, knots: Sequence[tuple[float, float, float]]) -> np.ndarray:
    """Piecewise cubic Hermite through knots (time, value, slope); constant outside."""
    ts = np.array([k[0] for k in knots])
    ys = np.array([k[1] for k in knots])
    ms = np.array([k[2] for k in knots])
    out = np.empty_like(t, dtype=np.float64)
    out[t <= ts[0]] = ys[0]
    out[t >= ts[-1]] = ys[-1]
    for j in range(len(ts) - 1):
        sel = (t >= ts[j]) & (t < ts[j + 1])
        h = ts[j + 1] - ts[j]
        u = (t[sel] - ts[j]) / h
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        out[sel] = h00 * ys[j] + h10 * h * ms[j] + h01 * ys[j + 1] + h11 * h * ms[j + 1]
    return out


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _rot(beta: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Rotate body-frame vectors (..., 2) = (forward, up) by beta (counter-clockwise, head up)."""
    c, s = np.cos(beta), np.sin(beta)
    return np.stack([vec[..., 0] * c - vec[..., 1] * s, vec[..., 0] * s + vec[..., 1] * c], -1)


def backflip_kinematics(p: BackflipParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Clean world positions (T, 6, 3), contact (T, 4), beta (T,) and the event truth."""
    n = int(round(p.duration_s * p.fps))
    t = np.arange(n) / p.fps
    t_to, t_ld = p.takeoff, p.takeoff + p.flight_time_s
    beta_ld = 2 * np.pi + p.landing_beta_extra
    # Origin height at take-off: hind feet on the ground under an extended hind leg.
    hip_to = _rot(np.array(p.takeoff_beta), np.array(p.hip))
    z_to = -hip_to[1] + p.hind_leg_m
    hip_ld = _rot(np.array(beta_ld), np.array(p.hip))
    z_ld = -hip_ld[1] + p.hind_leg_m
    vz = (z_ld - z_to + 0.5 * G * p.flight_time_s**2) / p.flight_time_s
    vz_ld = vz - G * p.flight_time_s
    omega = (beta_ld - p.takeoff_beta) / p.flight_time_s
    sh_fd = _rot(np.array(2 * np.pi + 0.05), np.array(p.shoulder))
    z_fd = -sh_fd[1] + p.fore_leg_m * 0.8
    s_to = -0.05
    beta = _hermite(
        t,
        [
            (0.0, p.stand_beta, 0.0),
            (p.crouch_start, p.stand_beta, 0.0),
            (p.front_liftoff, p.crouch_beta, 0.0),
            (t_to, p.takeoff_beta, omega),
            (t_ld, beta_ld, omega),
            (p.front_touchdown, 2 * np.pi + 0.05, -1.0),
            (p.stand_again, 2 * np.pi + p.stand_beta, 0.0),
        ],
    )
    z_o = _hermite(
        t,
        [
            (0.0, p.stand_height_m, 0.0),
            (p.crouch_start, p.stand_height_m, 0.0),
            (p.front_liftoff, p.crouch_height_m, 0.0),
            (t_to, z_to, vz),
            (t_ld, z_ld, vz_ld),
            (p.front_touchdown, z_fd, -0.8),
            (p.front_touchdown + 0.15, p.absorb_height_m, 0.0),
            (p.stand_again, p.stand_height_m, 0.0),
        ],
    )
    s_o = _hermite(
        t,
        [
            (0.0, 0.0, 0.0),
            (p.crouch_start, 0.0, 0.0),
            (p.front_liftoff, -0.03, 0.0),
            (t_to, s_to, p.flight_vx_m_s),
            (t_ld, s_to + p.flight_vx_m_s * p.flight_time_s, p.flight_vx_m_s),
            (p.stand_again, s_to + p.flight_vx_m_s * p.flight_time_s - 0.06, 0.0),
        ],
    )
    flight = (t >= t_to) & (t < t_ld)
    tau = t[flight] - t_to
    z_o[flight] = z_to + vz * tau - 0.5 * G * tau**2
    beta[flight] = p.takeoff_beta + omega * tau
    s_o[flight] = s_to + p.flight_vx_m_s * tau

    world = np.zeros((n, 6, 3))
    origin = np.stack([s_o, z_o], -1)
    half = p.body_length_m / 2
    world[:, 0, [0, 2]] = origin + _rot(beta, np.array([half, 0.0]))
    world[:, 1, [0, 2]] = origin + _rot(beta, np.array([-half, 0.0]))

    contact = np.zeros((n, 4), dtype=bool)
    events = {
        "crouch_start": p.crouch_start,
        "front_liftoff": p.front_liftoff,
        "takeoff": t_to,
        "hind_touchdown": t_ld,
        "front_touchdown": p.front_touchdown,
        "stand": p.stand_again,
    }
    for i, foot in enumerate(FEET):
        fore = foot[0] == "F"
        left = foot[1] == "L"
        attach = np.array(p.shoulder if fore else p.hip)
        tuck_vec = np.array(p.tuck_fore if fore else p.tuck_hind)
        lift = p.front_liftoff if fore else t_to
        land = p.front_touchdown if fore else t_ld
        stagger = p.left_stagger_m if left else 0.0
        stand0 = np.array([_rot(np.array(p.stand_beta), attach)[0] + stagger, 0.0])
        i_lift = int(np.searchsorted(t, lift))
        # Leg (foot relative to its attachment, body frame) at lift-off: where the planted foot is.
        lift_vec = _rot(-beta[i_lift], stand0 - np.array([stagger, 0.0]) - origin[i_lift]) - attach
        # ... and at touchdown: straight down in the world, long enough to reach the ground.
        beta_land = beta_ld if not fore else 2 * np.pi + 0.05
        land_len = p.hind_leg_m if not fore else 0.8 * p.fore_leg_m
        land_vec = _rot(np.array(-beta_land), np.array([0.0, -land_len]))
        a_w = _smoothstep((t - lift) / 0.15)[:, None]
        b_w = _smoothstep((t - (land - 0.2)) / 0.2)[:, None]
        legv = (1 - b_w) * ((1 - a_w) * lift_vec + a_w * tuck_vec) + b_w * land_vec
        pos = origin + _rot(beta, attach + legv)
        pos[:, 0] += stagger
        i_land = int(np.searchsorted(t, land))
        ground_end = np.array([pos[i_land, 0], 0.0])
        idx = np.arange(n)
        on = (idx <= i_lift) | (idx >= i_land)
        pos[idx <= i_lift] = stand0
        pos[idx >= i_land] = ground_end
        depth = (1.0 if left else -1.0) * p.foot_half_width_m * p.facing
        world[:, 2 + i] = np.stack([pos[:, 0], np.full(n, depth), pos[:, 1]], -1)
        contact[:, i] = on
    facts = {
        "events_s": {k: round(float(v), 6) for k, v in events.items()},
        "flight_time_s": p.flight_time_s,
        "takeoff_velocity_m_s": [round(p.flight_vx_m_s, 6), round(float(vz), 6)],
        "flight_angular_velocity_rad_s": round(float(omega), 6),
        "peak_origin_height_m": round(float(z_to + vz**2 / (2 * G)), 6),
        "beta_start_rad": round(float(beta[0]), 6),
        "beta_end_rad": round(float(beta[-1]), 6),
        "rotation_rad": round(float(beta[-1] - beta[0]), 6),
    }
    return world, contact, beta, facts


# --------------------------------------------------------------------------------------------- #
# Camera and tracking errors


def project(world: np.ndarray, cam: Camera, facing: int, fps: float) -> np.ndarray:
    """World (T, K, 3) -> image (T, K, 2), x right, y down, with the camera panning (see Camera)."""
    n = world.shape[0]
    tt = np.arange(n) / fps
    origin_s = 0.5 * (world[:, 0, 0] + world[:, 1, 0])
    # Pan: follow the origin's linear trend, minus the drift from u_start to u_end.
    a, b = np.polyfit(tt, origin_s, 1) if n > 1 else (0.0, origin_s[0])
    trend = a * tt + b
    u_lin = cam.u_start + (cam.u_end - cam.u_start) * (tt / tt[-1] if n > 1 else 0.0)
    cx = cam.image_size[0] / 2
    # Image column of the origin: cx + ppm * facing * (s - cam_s) = u_lin.
    cam_s = trend - (u_lin - cx) / (cam.ppm * facing)
    f = cam.ppm * cam.distance
    cy = cam.ground_v - cam.ppm * cam.height
    depth = cam.distance + world[..., 1]
    u = cx + f * facing * (world[..., 0] - cam_s[:, None]) / depth
    v = cy - f * (world[..., 2] - cam.height) / depth
    return np.stack([u, v], -1)


def _overlaps(events: list[tuple[int, int, int]], k: int, a: int, b: int, pad: int) -> bool:
    return any(kk == k and a < bb + pad and aa < b + pad for kk, aa, bb in events)


def corrupt(clean_px: np.ndarray, world: np.ndarray, c: Corruption) -> tuple[np.ndarray, np.ndarray, dict]:
    """A pose estimator's view of clean tracks: noise, likelihoods, occlusions, left/right swaps."""
    rng = np.random.default_rng(c.seed)
    n, K = clean_px.shape[:2]
    xy = clean_px + rng.normal(0.0, c.noise_px, clean_px.shape)
    lik = 1.0 - 0.1 * rng.beta(1.2, 8.0, (n, K))
    occluded = np.zeros((n, K), dtype=bool)
    # Far-side foot passing behind the near-side one: reported at the near foot, low likelihood.
    crossings = []
    if c.crossing_px > 0:
        for a, b in ((2, 3), (4, 5)):
            far, near = (a, b) if world[0, a, 1] > world[0, b, 1] else (b, a)
            close = np.abs(clean_px[:, far, 0] - clean_px[:, near, 0]) < c.crossing_px
            for t in np.flatnonzero(close):
                xy[t, far] = xy[t, near] + rng.normal(0.0, 2.0, 2)
                lik[t, far] = rng.uniform(0.05, 0.45)
                occluded[t, far] = True
            m = np.concatenate([[False], close, [False]]).astype(np.int8)
            d = np.diff(m)
            crossings += [(int(far), int(s), int(e)) for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]
    events: list[tuple[int, int, int]] = [(int(k), int(a), int(b)) for k, a, b in crossings]
    occl: list[tuple[int, int, int]] = []
    weights = np.array([0.5, 0.5, 1.0, 1.0, 1.0, 1.0])
    tries = 0
    while len(occl) < c.n_occlusions and tries < 1000:
        tries += 1
        k = int(rng.choice(K, p=weights / weights.sum()))
        length = int(rng.integers(1, c.max_occlusion + 1))
        a = int(rng.integers(1, n - length - 1))
        if _overlaps(events, k, a, a + length, pad=3):
            continue
        events.append((k, a, a + length))
        occl.append((k, a, a + length))
        xy[a : a + length, k] += rng.normal(0.0, 15.0, (length, 2))
        lik[a : a + length, k] = rng.uniform(0.02, 0.4, length)
        occluded[a : a + length, k] = True
    swaps: list[tuple[int, int, int]] = []
    tries = 0
    while len(swaps) < c.n_swaps and tries < 1000:
        tries += 1
        pair = (2, 3) if rng.random() < 0.5 else (4, 5)
        length = int(rng.integers(1, c.max_swap + 1))
        a = int(rng.integers(2, n - length - 2))
        sep = np.abs(clean_px[a : a + length, pair[0]] - clean_px[a : a + length, pair[1]]).max(axis=-1)
        if sep.min() < 20.0:
            continue  # a swap of two feet in the same place is invisible
        if any(_overlaps(events, k, a, a + length, pad=3) for k in pair):
            continue
        xy[a : a + length, pair[0]], xy[a : a + length, pair[1]] = (
            xy[a : a + length, pair[1]].copy(),
            xy[a : a + length, pair[0]].copy(),
        )
        lik[a : a + length, list(pair)] = rng.uniform(0.8, 0.97, (length, 2))
        swaps.append((pair[0], a, a + length))
        for k in pair:
            events.append((k, a, a + length))
    report = {
        "noise_px": c.noise_px,
        "seed": c.seed,
        "occlusions": sorted([{"role": ROLES[k], "start": a, "stop": b} for k, a, b in occl], key=lambda e: (e["start"], e["role"])),
        "crossing_occlusions": sorted([{"role": ROLES[k], "start": int(a), "stop": int(b)} for k, a, b in crossings], key=lambda e: (e["start"], e["role"])),
        "swaps": sorted(
            [{"roles": [ROLES[k], ROLES[k + 1]], "start": a, "stop": b} for k, a, b in swaps], key=lambda e: e["start"]
        ),
        "occluded_fraction": {r: round(float(occluded[:, i].mean()), 6) for i, r in enumerate(ROLES)},
    }
    return xy, np.clip(lik, 0.0, 1.0), report


# --------------------------------------------------------------------------------------------- #
# Clips


def gait_truth(p: GaitParams, n: int) -> dict:
    """Ground truth of a generated gait clip of `n` frames (the sidecar's "truth", see `example_truth`)."""
    order = sorted(range(4), key=lambda i: p.phase_offsets[i])
    return {
        "kind": "gait",
        "animal": p.animal,
        "gait": p.gait,
        "fps": p.fps,
        "n_frames": n,
        "duration_s": round(n / p.fps, 6),
        "facing": "right" if p.facing > 0 else "left",
        "period_s": p.period_s,
        "period_frames": round(p.period_s * p.fps, 6),
        "stride_frequency_hz": round(1.0 / p.period_s, 6),
        "stride_length_m": p.stride_length_m,
        "speed_m_s": round(p.stride_length_m / p.period_s, 6),
        "n_cycles": round(n / p.fps / p.period_s, 6),
        "duty_factor": dict(zip(FEET, p.duty_factor)),
        "phase_offsets": dict(zip(FEET, p.phase_offsets)),
        "footfall_order": [FEET[i] for i in order],
        "swing_height_m": dict(zip(FEET, p.swing_height_m)),
        "body_length_m": p.body_length_m,
        "pixels_per_metre": p.camera.ppm,
        "start_phase": p.start_phase,
    }


def simulate_gait(p: GaitParams, sources: Sequence[str] = ()) -> Clip:
    """A gait clip of any `GaitParams` (deterministic: its corruption's seed), e.g. a variant of one of
    `GAITS` made with ``dataclasses.replace``; `sources` go into its truth."""
    world, contact, beta = gait_kinematics(p)
    return _clip(p.name, p.animal, gait_truth(p, world.shape[0]), world, contact, beta, p.camera, p.corruption,
                 p.facing, p.fps, list(sources))


def simulate(name: str) -> Clip:
    """Generate one example clip (deterministic)."""
    if name in GAITS:
        return simulate_gait(GAITS[name], SOURCES[name])
    if name == BACKFLIP.name:
        p = BACKFLIP
        world, contact, beta, facts = backflip_kinematics(p)
        n = world.shape[0]
        truth = {
            "kind": "aperiodic",
            "animal": p.animal,
            "motion": "standing backflip",
            "fps": p.fps,
            "n_frames": n,
            "duration_s": round(n / p.fps, 6),
            "facing": "right" if p.facing > 0 else "left",
            **facts,
            "body_length_m": p.body_length_m,
            "pixels_per_metre": p.camera.ppm,
        }
        return _clip(name, p.animal, truth, world, contact, beta, p.camera, p.corruption, p.facing, p.fps, SOURCES[name])
    raise KeyError(f"unknown example {name!r}; examples are {list(NAMES)}")


def _clip(name: str, animal: str, truth: dict, world: np.ndarray, contact: np.ndarray, beta: np.ndarray, cam: Camera,
          corr: Corruption, facing: int, fps: float, sources: list[str]) -> Clip:
    """The camera's view and the pose estimator's errors of kinematics `world`, as a `Clip`."""
    clean = project(world, cam, facing, fps)
    xy, lik, report = corrupt(clean, world, corr)
    truth["contact_fraction"] = {f: round(float(contact[:, i].mean()), 6) for i, f in enumerate(FEET)}
    truth["tracking"] = report
    truth["sources"] = sources
    truth["animal"] = animal
    return Clip(
        name=name,
        fps=fps,
        image_size=cam.image_size,
        world=world,
        clean_px=clean,
        xy_px=xy,
        likelihood=lik,
        contact=contact,
        beta=np.unwrap(beta),
        truth=truth,
    )


def write_example(name: str, out_dir: str | Path = DATA_DIR) -> Path:
    """Generate `name` and write ``<out_dir>/<name>.csv`` and its ``.json`` sidecar."""
    return write_clip(simulate(name), Path(out_dir) / f"{name}.csv")


def write_clip(clip: Clip, path: str | Path) -> Path:
    """`clip` as a DeepLabCut CSV at `path` with its ``.json`` sidecar (fps, image size, the "vian"
    mapping and the truth)."""
    name = clip.name
    scorer = "DLC_resnet50_vian" + "".join(w.capitalize() for w in name.split("_")) + "Jan1shuffle1_100000"
    return write_dlc_csv(
        Path(path),
        clip.xy_px,
        clip.likelihood,
        BODYPARTS,
        scorer=scorer,
        fps=clip.fps,
        image_size=clip.image_size,
        meta={
            "generator": "python -m vian_jax.examples.generate",
            "mapping": "vian",
            "truth": json.loads(json.dumps(clip.truth)),
        },
    )


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: write all example clips."""
    ap = argparse.ArgumentParser(prog="python -m vian_jax.examples.generate", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DATA_DIR, help=f"output folder (default: {DATA_DIR})")
    args = ap.parse_args(argv)
    for name in NAMES:
        path = write_example(name, args.out)
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB) and {path.with_suffix('.json').name}")


if __name__ == "__main__":
    main()
