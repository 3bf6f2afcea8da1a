"""Video helpers (OpenCV): a video's properties, and the cleaned keypoints drawn over its frames."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from vian_jax.motion.keypoints.core import Keypoints
from vian_jax.motion.keypoints.errors import KeypointsError, KeypointsWarning
from vian_jax.motion.keypoints.mapping import ROLES

#: BGR colour per role (head, rump, FR, FL, RR, RL): right feet warm, left feet cool.
ROLE_COLORS: tuple[tuple[int, int, int], ...] = (
    (255, 255, 255),
    (160, 160, 160),
    (0, 0, 255),
    (255, 128, 0),
    (0, 165, 255),
    (255, 0, 160),
)


def _cv2():
    import cv2

    return cv2


def video_info(path: str | Path) -> tuple[float, int, int, int]:
    """(fps, width, height, n_frames) of a video file, as OpenCV reports them."""
    cv2 = _cv2()
    path = Path(path)
    if not path.exists():
        raise KeypointsError(f"{path}: no such video file")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise KeypointsError(f"{path}: OpenCV cannot open this video")
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()
    if w <= 0 or h <= 0:
        raise KeypointsError(f"{path}: OpenCV reports no frame size; not a readable video")
    return fps, w, h, n


def _image_points(kp: Keypoints, t: int) -> np.ndarray:
    """(6, 2) image coordinates (y down) of frame t; NaN where missing."""
    p = kp.xy[t].copy()
    p[:, 1] = kp.y_flip_ref - p[:, 1]
    return p


def draw_keypoints(frame: np.ndarray, kp: Keypoints, t: int, radius: int = 5, thickness: int = 2) -> np.ndarray:
    """Draw frame t of `kp` on a BGR image (in place; also returned).

    The spine joins head and rump; each foot joins a point on the spine (a quarter of the way from
    the head for fore feet, from the rump for hind feet). Interpolated points are drawn hollow.
    """
    cv2 = _cv2()
    p = _image_points(kp, t)
    ok = np.isfinite(p).all(axis=-1)

    def ipt(q):
        return int(round(float(q[0]))), int(round(float(q[1])))

    if ok[0] and ok[1]:
        cv2.line(frame, ipt(p[0]), ipt(p[1]), (200, 200, 200), thickness, cv2.LINE_AA)
        shoulder = p[0] + 0.25 * (p[1] - p[0])
        hip = p[1] + 0.25 * (p[0] - p[1])
        for k, anchor in ((2, shoulder), (3, shoulder), (4, hip), (5, hip)):
            if ok[k]:
                cv2.line(frame, ipt(anchor), ipt(p[k]), ROLE_COLORS[k], max(1, thickness - 1), cv2.LINE_AA)
    for k in range(len(ROLES)):
        if ok[k]:
            fill = -1 if not kp.interpolated[t, k] else max(1, thickness - 1)
            cv2.circle(frame, ipt(p[k]), radius, ROLE_COLORS[k], fill, cv2.LINE_AA)
    return frame


def write_overlay(
    video_path: str | Path | None,
    keypoints: Keypoints,
    out_path: str | Path,
    *,
    image_size: tuple[int, int] | None = None,
    radius: int = 5,
    label: bool = True,
) -> Path:
    """Draw the cleaned keypoints (and skeleton lines) on every frame and write an mp4 (mp4v).

    Args:
        video_path: the video the keypoints were tracked on; None draws on a black canvas of
            `image_size` (default: the keypoints' image size), for clips with no video.
        keypoints: from `load_keypoints`; y is flipped back with its `y_flip_ref`.
        out_path: the .mp4 to write.
        label: print the frame number, time and role legend in the corner.

    Keypoint frame 0 is the video's frame `keypoints.first_frame` (a file whose frame index starts
    above 0); frames beyond the shorter of video and keypoints are not written; a length mismatch warns.
    Returns `out_path`.
    """
    cv2 = _cv2()
    out_path = Path(out_path)
    kp = keypoints
    cap = None
    if video_path is not None:
        fps_v, w, h, n_v = video_info(video_path)
        cap = cv2.VideoCapture(str(video_path))
        if kp.first_frame:  # keypoint frame 0 is the video's frame `first_frame`
            cap.set(cv2.CAP_PROP_POS_FRAMES, kp.first_frame)
            n_v = max(0, n_v - kp.first_frame)
        fps = fps_v if fps_v > 0 else kp.fps
        if kp.image_size is not None and tuple(kp.image_size) != (w, h):
            warnings.warn(
                f"{video_path}: video is {w}x{h} but {kp.source} says {kp.image_size[0]}x{kp.image_size[1]}",
                KeypointsWarning,
                stacklevel=2,
            )
    else:
        size = image_size or kp.image_size
        if size is None:
            raise KeypointsError(f"{kp.source}: no video and no image size; pass image_size=(width, height)")
        w, h = int(size[0]), int(size[1])
        n_v, fps = kp.n_frames, kp.fps
    out_path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(out_path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        if cap is not None:
            cap.release()
        raise KeypointsError(f"{out_path}: OpenCV cannot write an mp4v video here")
    n = 0
    try:
        while n < kp.n_frames:
            if cap is not None:
                ok, frame = cap.read()
                if not ok:
                    break
            else:
                frame = np.zeros((h, w, 3), dtype=np.uint8)
            draw_keypoints(frame, kp, n, radius=radius)
            if label:
                txt = f"frame {kp.first_frame + n}  t={n / kp.fps:.2f}s"
                cv2.putText(frame, txt, (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
                for k, r in enumerate(ROLES):
                    cv2.putText(frame, r, (10 + 52 * k, 44), cv2.FONT_HERSHEY_SIMPLEX, 0.5, ROLE_COLORS[k], 1, cv2.LINE_AA)
            writer.write(frame)
            n += 1
    finally:
        writer.release()
        if cap is not None:
            cap.release()
    if n != kp.n_frames or (video_path is not None and n_v > 0 and n_v != kp.n_frames):
        warnings.warn(
            f"{out_path}: keypoints have {kp.n_frames} frames, video {n_v}; wrote {n}",
            KeypointsWarning,
            stacklevel=2,
        )
    return out_path
