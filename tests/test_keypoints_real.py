"""Real video as users hold it: flat keypoint tables, near-side-only clips, the frames worth using,
mappings the motion contradicts, and the real mouse clips (skipped without the shared folder)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from vian_jax import config as config_lib
from vian_jax.motion import reference as R
from vian_jax.motion.keypoints import KeypointsError, KeypointsWarning, ROLES, body_frame, load_keypoints, write_dlc_csv
from vian_jax.motion.reference_cli import main as reference_main

from test_keypoints import VIAN_PARTS, walker


def _shared() -> Path:
    env = os.environ.get("VIAN_SHARED")
    for cand in ([Path(env)] if env else []) + [Path(__file__).resolve().parents[2] / "shared"]:
        if cand.is_dir():
            return cand
    return Path("/nonexistent")


SHARED = _shared()
REAL_DLC = SHARED / "data" / "real_dlc"
MOCAP = SHARED / "data" / "dog_mocap"
needs_mouse = pytest.mark.skipif(not REAL_DLC.is_dir(), reason="real mouse DLC files (shared/data/real_dlc) not found; set VIAN_SHARED")
needs_mocap = pytest.mark.skipif(not MOCAP.is_dir(), reason="dog mocap data (shared/data/dog_mocap) not found; set VIAN_SHARED")
MOUSE15 = REAL_DLC / "PCCD3_Mouse15_25mm_run3-6DLC_resnet50_SIMINewOct24shuffle1_200000.csv"
MOUSE17 = REAL_DLC / "PCCD3_Mouse17_25mm_run3-6DLC_resnet50_SIMINewOct24shuffle1_200000.csv"
#: AutoGaitA's own configuration for these example files uses 100 Hz.
MOUSE_FPS = 100.0


def _mouse_mapping(side: str) -> dict[str, str]:
    return {"head": "Nose", "rump": "Tail base", f"F{side}": "Front paw tao", f"R{side}": "Hind paw tao"}


def _circ(a, b) -> float:
    d = np.mod(np.asarray(a, float) - np.asarray(b, float), 1.0)
    return float(np.minimum(d, 1.0 - d).max())


def _quiet_reference(kp, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", R.GaitWarning)
        return R.build_reference(kp, **kw)


def stepping_walker(T: int = 80, facing: int = 1, period: int = 20, duty: float = 0.6, speed: float = 3.0) -> np.ndarray:
    """(T, 6, 2) image coordinates (y down, ROLES order) of a side-view walk whose feet stand still
    on the ground in stance (a fixed camera) and swing forward, lifted, in the rest of the cycle;
    touch-downs FR 0, RL 0.25, FL 0.5, RR 0.75 of the cycle (a lateral-sequence walk)."""
    t = np.arange(T, dtype=np.float64)
    cx = 200.0 + speed * t
    xy = np.zeros((T, 6, 2))
    xy[:, 0] = np.stack([cx + 100, np.full(T, 200.0)], -1)
    xy[:, 1] = np.stack([cx - 100, np.full(T, 210.0)], -1)
    stride = speed * period
    for k, (dx, td) in enumerate([(70, 0.0), (60, 0.5), (-70, 0.75), (-80, 0.25)]):
        ph = np.mod(t / period - td, 1.0)  # 0: touch-down
        cyc = np.floor(t / period - td)
        swing = ph >= duty
        s = np.where(swing, (ph - duty) / (1 - duty), 0.0)  # swing progress 0..1
        x0 = 200.0 + dx + stride * (cyc + td + 0.5 * duty)  # where the foot stands this cycle
        xy[:, 2 + k, 0] = x0 + stride * s
        xy[:, 2 + k, 1] = 400.0 - 15.0 * np.sin(np.pi * s) * swing
    xy[..., 0] = 320.0 + facing * (xy[..., 0] - 320.0)
    return xy


def _write_flat(path: Path, xy: np.ndarray, lik: np.ndarray, parts, style: str, frames=None, header_extra=(), rows_extra=None):
    """A flat table of (T, K, 2) image coordinates: style "_" (<part>_x ... _likelihood) or "." (SLEAP)."""
    T = xy.shape[0]
    frames = np.arange(T) if frames is None else frames
    sep, score = ("_", "likelihood") if style == "_" else (".", "score")
    head = [*header_extra, "frame" if style == "_" else "frame_idx"]
    for p in parts:
        head += [f"{p}{sep}x", f"{p}{sep}y", f"{p}{sep}{score}"]
    lines = [",".join(head)]
    for t in range(T):
        cells = [*(rows_extra(t) if rows_extra else []), str(int(frames[t]))]
        for k in range(len(parts)):
            x, y = xy[t, k]
            cells += ["" if not np.isfinite(x) else f"{x:.3f}", "" if not np.isfinite(y) else f"{y:.3f}", f"{lik[t, k]:.3f}"]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------------------------------------- #
# Flat tables


def test_flat_table_underscore_layout_reads_like_the_dlc_file(tmp_path):
    xy = walker(40)
    lik = np.full((40, 6), 0.95)
    flat = _write_flat(tmp_path / "flat.csv", xy, lik, VIAN_PARTS, "_", frames=np.arange(100, 140))
    dlc = write_dlc_csv(tmp_path / "dlc.csv", xy, lik, VIAN_PARTS)
    a = load_keypoints(flat, fps=30, image_height=480)
    b = load_keypoints(dlc, fps=30, image_height=480)
    np.testing.assert_allclose(a.xy, b.xy, atol=1e-3)
    assert a.first_frame == 100 and a.layout == "flat table" and a.mapping_name == "vian"
    assert "flat table" in a.summary()


def test_sleap_csv_export_tracks_become_individuals_and_unread_columns_are_reported(tmp_path):
    """SLEAP's export: track,frame_idx,instance.score,<part>.x,<part>.y,<part>.score; two animals."""
    xy1, xy2 = walker(40), walker(40) + np.array([0.0, -150.0])
    lik = np.full((40, 6), 0.9)
    path = tmp_path / "sleap.csv"
    lines = ["track,frame_idx,instance.score," + ",".join(f"{p}.x,{p}.y,{p}.score" for p in VIAN_PARTS)]
    for t in range(40):
        for name, xy in (("mouse_a", xy1), ("mouse_b", xy2)):
            if name == "mouse_b" and t % 10 == 3:
                continue  # a frame without this animal
            cells = [name, str(t), "0.97"] + [f"{v:.3f}" for k in range(6) for v in (*xy[t, k], lik[t, k])]
            lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(KeypointsError, match=r"several individuals \['mouse_a', 'mouse_b'\]; pass individual="):
        load_keypoints(path, fps=30)
    kp = load_keypoints(path, fps=30, individual="mouse_b", image_height=480)
    np.testing.assert_allclose(kp.xy[5, 0], [xy2[5, 0, 0], 480 - xy2[5, 0, 1]], atol=1e-3)
    assert kp.interpolated[3].all() and not kp.interpolated[4].any()  # its missing frames are gaps, filled
    assert kp.unread_columns == ("instance.score",)
    assert "columns not read (no body-part coordinate): instance.score" in kp.summary()


def test_flat_table_errors_name_the_file_and_what_was_expected(tmp_path):
    bad = tmp_path / "notes.csv"
    bad.write_text("video,comment\nv1.mp4,hello\n")
    with pytest.raises(KeypointsError, match=r"notes\.csv: unknown format: the first cell is 'video'.*<part>_x, <part>_y"):
        load_keypoints(bad, fps=30)
    xy, lik = walker(20), np.full((20, 6), 0.9)
    dup = _write_flat(tmp_path / "dup.csv", xy, lik, VIAN_PARTS, "_", frames=np.r_[np.arange(10), np.arange(9, 19)])
    with pytest.raises(KeypointsError, match=r"dup\.csv: lines 11 and 12 are both frame 9"):
        load_keypoints(dup, fps=30)
    two = _write_flat(tmp_path / "two.csv", xy, lik, VIAN_PARTS, "_", header_extra=["video"],
                      rows_extra=lambda t: ["a.mp4" if t < 10 else "b.mp4"])
    with pytest.raises(KeypointsError, match=r"two\.csv: column 'video' names 2 videos \(a\.mp4, b\.mp4\)"):
        load_keypoints(two, fps=30)
    text = (tmp_path / "one.csv")
    _write_flat(text, xy, lik, VIAN_PARTS, "_", header_extra=["video"], rows_extra=lambda t: ["a.mp4"])
    assert load_keypoints(text, fps=30).unread_columns == ()  # one video: the column is understood


# ---------------------------------------------------------------------------------------------- #
# The frames worth using


def _in_and_out(tmp_path: Path) -> Path:
    """The walker (100 frames) out of view for its first 30 and last 25 frames."""
    xy = walker(100)
    lik = np.full((100, 6), 0.95)
    lik[:30] = 0.01
    lik[75:] = 0.02
    return write_dlc_csv(tmp_path / "c.csv", xy, lik, VIAN_PARTS, fps=30, image_size=(640, 480)), xy


def test_automatic_frames_keep_the_stretch_in_view_and_say_what_was_left_out(tmp_path):
    path, xy = _in_and_out(tmp_path)
    kp = load_keypoints(path)
    assert (kp.frames_how, kp.first_frame, kp.n_frames) == ("auto", 30, 45)
    np.testing.assert_allclose(kp.xy[0, 0, 0], xy[30, 0, 0], atol=1e-3)
    assert kp.left_out[0].startswith("frames 0..29: not in view") and kp.left_out[1].startswith("frames 75..99: not in view")
    assert "frames used: 30..74 of the file's 0..99, chosen automatically" in kp.summary()
    with pytest.raises(KeypointsError, match=r"head \(head\) missing in 55% of frames"):
        load_keypoints(path, frames="all")  # the whole file, as before


def test_frames_start_stop_are_video_frame_numbers(tmp_path):
    path, xy = _in_and_out(tmp_path)
    kp = load_keypoints(path, frames="40:60")
    assert (kp.frames_how, kp.first_frame, kp.n_frames) == ("given", 40, 20)
    np.testing.assert_allclose(kp.xy[0, 2, 0], xy[40, 2, 0], atol=1e-3)
    assert kp.left_out == ("frames 0..39: before frames=START", "frames 60..99: after frames=:STOP")
    with pytest.raises(KeypointsError, match=r"c\.csv: frames=90:200 lies outside the file's frames 0\.\.99"):
        load_keypoints(path, frames="90:200")
    with pytest.raises(KeypointsError, match=r"frames='5-9': expected START:STOP"):
        load_keypoints(path, frames="5-9")


def test_automatic_frames_leave_out_a_turn_and_travel_the_other_way(tmp_path):
    """60 frames walking right, then head and rump exchange places (the tracker flips the body
    axis) for 25 frames: the longest stretch with one body axis is kept."""
    xy = walker(100)
    xy[60:85, [0, 1]] = xy[60:85, [1, 0]]
    path = write_dlc_csv(tmp_path / "c.csv", xy, np.full((100, 6), 0.95), VIAN_PARTS, fps=30, image_size=(640, 480))
    kp = load_keypoints(path)
    assert (kp.first_frame, kp.n_frames) == (0, 60)
    assert any("frames 60..60: the body axis flips" in r for r in kp.left_out), kp.left_out


def test_right_to_left_clip_is_mirrored_not_refused(tmp_path):
    xy = walker(60, facing=-1)
    path = write_dlc_csv(tmp_path / "c.csv", xy, np.full((60, 6), 0.95), VIAN_PARTS, fps=30, image_size=(640, 480))
    kp = load_keypoints(path)
    assert kp.n_frames == 60 and body_frame(kp).facing == -1


def test_frames_option_on_both_command_lines(tmp_path, capsys):
    path, _ = _in_and_out(tmp_path)
    from vian_jax.learn import runs

    cfg = config_lib.compose([f"clip={path}", "frames=40:60"])
    assert cfg.frames == "40:60" and "frames: 40:60" in config_lib.to_yaml(cfg).splitlines()  # recorded in config.yaml
    assert (runs.load_clip(cfg).first_frame, runs.load_clip(cfg).n_frames) == (40, 20)
    with pytest.raises(KeypointsError, match="frames='40-60': expected START:STOP"):
        config_lib.compose([f"clip={path}", "frames=40-60"])
    assert reference_main([str(path), "--out", str(tmp_path / "r.npz"), "--frames", "4O:60"]) == 2
    assert "--frames '4O:60': expected START:STOP" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------- #
# Mappings that cannot be wrong


def _walker_file(tmp_path: Path, xy: np.ndarray, name: str = "c.csv") -> Path:
    return write_dlc_csv(tmp_path / name, xy, np.full(xy.shape[:2], 0.95), VIAN_PARTS, fps=30, image_size=(640, 480))


def test_one_body_part_for_two_roles_is_an_error(tmp_path):
    path = _walker_file(tmp_path, walker(40))
    m = dict(zip(ROLES, VIAN_PARTS)) | {"RL": "rear_right_foot"}
    with pytest.raises(KeypointsError, match=r"body part 'rear_right_foot' is mapped to both RR and RL"):
        load_keypoints(path, m)


def test_head_and_rump_exchanged_is_an_error_naming_the_fix(tmp_path):
    """The walker moves right over a still ground (fixed camera): with head and rump exchanged the
    body would travel toward its rump. Also with a camera that follows the animal."""
    xy = stepping_walker(60)
    m = dict(zip(ROLES, VIAN_PARTS)) | {"head": "rump", "rump": "head"}
    with pytest.raises(KeypointsError, match=r"head \(rump\) and rump \(head\) look exchanged.*mapping\.head=head mapping\.rump=rump"):
        load_keypoints(_walker_file(tmp_path, xy), m)
    follow = xy - np.array([3.0, 0.0]) * np.arange(60)[:, None, None]  # the camera pans with the body
    with pytest.raises(KeypointsError, match="look exchanged"):
        load_keypoints(_walker_file(tmp_path, follow, "follow.csv"), m)
    load_keypoints(_walker_file(tmp_path, follow, "ok.csv"))  # the right mapping passes


def test_fore_and_hind_exchanged_is_an_error_naming_the_fix(tmp_path):
    path = _walker_file(tmp_path, stepping_walker(60))
    m = dict(zip(ROLES, VIAN_PARTS)) | {"FR": "rear_right_foot", "RR": "front_right_foot", "FL": "rear_left_foot", "RL": "front_left_foot"}
    with pytest.raises(KeypointsError, match=r"fore feet .* lie 0\.\d+ body lengths behind the hind feet.*mapping\.FR=front_right_foot mapping\.RR=rear_right_foot"):
        load_keypoints(path, m)


def test_left_right_swap_from_mid_clip_is_undone_and_named(tmp_path):
    """The fore feet's labels exchanged from frame 37 to the end (a lasting swap, not the 1-2 frame
    flickers `fix_pair_swaps` undoes): undone, with a warning naming the roles and frames."""
    xy = stepping_walker(60)
    swapped = xy.copy()
    swapped[37:, [2, 3]] = swapped[37:, [3, 2]]
    path = _walker_file(tmp_path, swapped)
    with pytest.warns(KeypointsWarning, match=r"FR/FL labels exchanged at frame\(s\) 37.*swapped back in frames \[37:60\]"):
        kp = load_keypoints(path)
    np.testing.assert_allclose(kp.xy[:, 2:4, 0], xy[:, 2:4, 0], atol=1e-3)
    assert "FR/FL labels exchanged" in kp.summary()


# ---------------------------------------------------------------------------------------------- #
# Near side only


def test_near_side_mapping_builds_the_far_side_half_a_cycle_later(tmp_path):
    xy = walker(80)  # period 20 frames; FL is FR half a cycle later, RL is RR ... in the walker
    path = _walker_file(tmp_path, xy)
    near = {"head": "head", "rump": "rump", "FR": "front_right_foot", "RR": "rear_right_foot"}
    kp = load_keypoints(path, near, period=20 / 30)
    assert kp.inferred == ("FL", "RL") and "far-side feet inferred (not seen): FL = FR half a cycle later" in kp.summary()
    fr, fl = body_frame(kp).feet[:, 0], body_frame(kp).feet[:, 1]
    np.testing.assert_allclose(fl[:60], fr[10:70], atol=1e-6)
    with pytest.raises(KeypointsError, match=r"mapping maps no hind foot"):
        load_keypoints(path, {"head": "head", "rump": "rump", "FR": "front_right_foot"})


@needs_mocap
@pytest.mark.parametrize("take,frames", [("dog_walk00_joint_pos.txt", (90, 480)), ("dog_walk04_joint_pos.txt", None)])
def test_near_side_of_a_real_dog_pace_and_trot_gives_the_four_foot_reference(tmp_path, take, frames):
    """The dog mocap takes filmed from the right: FR and RR only give the period, duty factors and
    footfall order of the reference from all four feet."""
    from vian_jax.examples.mocap import load_dog_mocap, side_view_track

    path = side_view_track(load_dog_mocap(MOCAP / take), frames=frames, seed=1).write(tmp_path / "dog.csv")
    full = R.gait_summary(_quiet_reference(load_keypoints(path, "vian")))
    kp = load_keypoints(path, {"head": "head", "rump": "rump", "FR": "front_right_foot", "RR": "rear_right_foot"})
    near = R.gait_summary(_quiet_reference(kp))
    assert kp.inferred == ("FL", "RL")
    assert near.period == pytest.approx(full.period, rel=0.02)
    assert np.abs(near.duty - full.duty).max() < 0.06
    assert _circ(near.offsets, full.offsets) < 0.08 and near.order == full.order


@needs_mocap
def test_near_side_of_a_canter_is_refused(tmp_path):
    from vian_jax.examples.mocap import load_dog_mocap, side_view_track

    path = side_view_track(load_dog_mocap(MOCAP / "dog_run02_joint_pos.txt"), seed=1).write(tmp_path / "canter.csv")
    with pytest.raises(KeypointsError, match=r"asymmetric gait \(canter or gallop\), whose far-side feet \['FL', 'RL'\] cannot be inferred"):
        load_keypoints(path, {"head": "head", "rump": "rump", "FR": "front_right_foot", "RR": "rear_right_foot"})


# ---------------------------------------------------------------------------------------------- #
# The real mouse clips


def _step_period(x: np.ndarray, ok: np.ndarray, frames: slice, still_px: float = 2.0, join: int = 8, min_stance: int = 5) -> float:
    """A paw's step cycle [frames] from the raw file, independently of the motion adaptor: with a
    fixed camera a paw in stance stands still (moves < `still_px` per frame); stance runs closer
    than `join` frames are one stance (tracking jitter), runs of at least `min_stance` frames
    count; the cycle is the mean touch-down interval within `frames`."""
    still = (np.abs(np.diff(x)) < still_px) & ok[1:] & ok[:-1]
    runs: list[list[int]] = []
    for t in np.flatnonzero(still[frames]) + frames.start:
        if runs and t - runs[-1][1] <= join:
            runs[-1][1] = t
        else:
            runs.append([t, t])
    td = [a for a, b in runs if b - a + 1 >= min_stance]
    return (td[-1] - td[0]) / (len(td) - 1)


@needs_mouse
@pytest.mark.parametrize("path,side,facing", [(MOUSE15, "R", 1), (MOUSE17, "L", -1)])
def test_real_mouse_clip_builds_a_reference_matching_its_step_cycles(path, side, facing):
    """Near side only, in view for a fifth of the video, Mouse17 walking right to left. The period
    matches the paws' own step cycles, read from the raw file; the far-side feet are the near ones
    half a cycle later. Mouse15's steps are irregular (its fold coherence is below 0.3): its period
    is the paws' median step cycle, measured, not given."""
    from vian_jax.motion.keypoints import read_dlc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", KeypointsWarning)
        kp = load_keypoints(path, _mouse_mapping(side), fps=MOUSE_FPS)
    assert kp.frames_how == "auto" and 240 <= kp.first_frame <= 260 and 170 <= kp.n_frames <= 200
    assert all("not in view" in r for r in kp.left_out)
    assert body_frame(kp).facing == facing and len(kp.inferred) == 2
    table = read_dlc(path)
    used = slice(kp.first_frame, kp.first_frame + kp.n_frames)
    steps = [_step_period(xy[:, 0], lik >= 0.6, used) for xy, lik in (table.series(None, p) for p in ("Front paw tao", "Hind paw tao"))]
    ref = _quiet_reference(kp)
    g = R.gait_summary(ref)
    assert g.period * MOUSE_FPS == pytest.approx(np.mean(steps), rel=0.1), (g.period, steps)
    assert dict(ref.meta)["period_from"] == ("step cycles" if path == MOUSE15 else "fold")
    assert ("the feet's median step cycle" in R.describe(ref)) == (path == MOUSE15)
    far = {"R": ("FL", "RL"), "L": ("FR", "RR")}[side]
    near = {"R": ("FR", "RR"), "L": ("FL", "RL")}[side]
    off = dict(zip(R.FOOT_NAMES, g.offsets))
    assert _circ(off[far[0]] - off[near[0]], 0.5) < 0.1 and _circ(off[far[1]] - off[near[1]], 0.5) < 0.1


@needs_mouse
def test_reference_cli_on_the_mouse_clip(tmp_path, capsys):
    m = "head=Nose,rump=Tail base,FL=Front paw tao,RL=Hind paw tao"
    code = reference_main([str(MOUSE17), "--out", str(tmp_path / "m.npz"), "--fps", "100", "--mapping", m,
                           "--figures", str(tmp_path / "fig")])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "far-side feet inferred (not seen): FR = FL half a cycle later" in out.out
    assert "frames used: 248..443" in out.out
    ref = R.load_reference(tmp_path / "m.npz")
    assert "FR=inferred" in dict(ref.meta)["mapping"] and "frames 248..443 (auto)" in dict(ref.meta)["mapping"]
    assert (tmp_path / "fig" / "cycle.png").is_file()


# ---------------------------------------------------------------------------------------------- #
# Your own clip, as a new user walks it


def test_mapping_guess_knows_feet_in_users_words():
    """Paws, hooves, feet and toes with or without side words; a file with one side's feet only gets
    a near-side guess, on the side the camera sees."""
    from vian_jax.motion.keypoints import guess_mapping

    assert guess_mapping(["nose", "tailbase", "forepaw_L", "forepaw_R", "hindpaw_L", "hindpaw_R"]) == {
        "head": "nose", "rump": "tailbase", "FR": "forepaw_R", "FL": "forepaw_L", "RR": "hindpaw_R", "RL": "hindpaw_L"}
    assert guess_mapping(["Snout", "Rump", "Front hoof", "Rear hoof"], facing=1) == {
        "head": "Snout", "rump": "Rump", "FR": "Front hoof", "RR": "Rear hoof"}
    assert guess_mapping(["head", "tail_base", "fore_foot", "hind_toe"], facing=-1) == {
        "head": "head", "rump": "tail_base", "FL": "fore_foot", "RL": "hind_toe"}


@needs_mouse
@pytest.mark.parametrize("path,side,facing", [(MOUSE15, "R", "right"), (MOUSE17, "L", "left")])
def test_no_mapping_proposes_the_near_side_of_the_mouse_in_both_syntaxes(path, side, facing):
    with pytest.raises(KeypointsError) as e:
        load_keypoints(path, fps=MOUSE_FPS)
    msg = str(e.value)
    assert f"faces {facing} in the image" in msg and f"the camera sees its {facing} side" in msg
    assert (f"python -m vian_jax.train: mapping.head=Nose mapping.rump='Tail base' mapping.F{side}='Front paw tao' "
            f"mapping.R{side}='Hind paw tao'") in msg
    assert f"--mapping 'head=Nose,rump=Tail base,F{side}=Front paw tao,R{side}=Hind paw tao'" in msg
    assert "?" not in msg.split("A guess")[1]
    guessed = msg.split("--mapping ")[1].strip("'")
    kp = load_keypoints(path, dict(p.split("=") for p in guessed.split(",")), fps=MOUSE_FPS, period=0.4)
    assert kp.inferred == tuple(f"{e}{'L' if side == 'R' else 'R'}" for e in "FR")


#: The mirror of each foot (FR <-> FL, RR <-> RL), as indices of R.FOOT_NAMES.
_MIRROR = [1, 0, 3, 2]


def _assert_mirror_images(left, right) -> None:
    """Two gait summaries of the same feet mapped as the left and as the right side are mirror
    images: equal period; each foot's duty factor that of its mirror; touch-down phases (after FR's)
    those of the mirror feet after FL's; the footfall order with left and right exchanged."""
    assert right.period == pytest.approx(left.period, rel=1e-9)
    np.testing.assert_allclose(right.duty, left.duty[_MIRROR], atol=1e-6)  # meta keeps 6 significant digits
    assert _circ(right.offsets, left.offsets[_MIRROR] - left.offsets[1]) < 1e-6, (left.offsets, right.offsets)
    swap = {"FR": "FL", "FL": "FR", "RR": "RL", "RL": "RR"}
    mirrored = [{swap[f] for f in step.split("+")} for step in left.order]
    start = next(k for k, step in enumerate(mirrored) if "FR" in step)  # the order starts at FR's step
    assert [set(s.split("+")) for s in right.order] == mirrored[start:] + mirrored[:start], (left.order, right.order)


@needs_mouse
@pytest.mark.parametrize("path", [MOUSE15, MOUSE17], ids=["Mouse15", "Mouse17"])
def test_near_side_mapped_as_left_or_right_gives_mirror_images_mouse(path):
    """The same paws mapped as FL/RL or as FR/RR (the period measured, not given), built from the
    keypoints (the reference command) and from their body-frame track (training)."""
    summaries = {"keypoints": [], "track": []}
    for side in ("L", "R"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kp = load_keypoints(path, _mouse_mapping(side), fps=MOUSE_FPS)
            summaries["keypoints"].append(R.gait_summary(_quiet_reference(kp)))
            summaries["track"].append(R.gait_summary(_quiet_reference(body_frame(kp))))
    _assert_mirror_images(*summaries["keypoints"])
    _assert_mirror_images(*summaries["track"])


@needs_mocap
def test_near_side_mapped_as_left_or_right_gives_mirror_images_dog(tmp_path):
    """The dog mocap's near side (filmed from the right: FR, RR) mapped as itself and as the left side."""
    from vian_jax.examples.mocap import load_dog_mocap, side_view_track

    path = side_view_track(load_dog_mocap(MOCAP / "dog_walk00_joint_pos.txt"), frames=(90, 480), seed=1).write(tmp_path / "dog.csv")
    left = load_keypoints(path, {"head": "head", "rump": "rump", "FL": "front_right_foot", "RL": "rear_right_foot"})
    right = load_keypoints(path, {"head": "head", "rump": "rump", "FR": "front_right_foot", "RR": "rear_right_foot"})
    _assert_mirror_images(R.gait_summary(_quiet_reference(left)), R.gait_summary(_quiet_reference(right)))


@needs_mouse
def test_reference_command_messages_name_its_own_options(capsys):
    """The reference command says --fps and --period where the library (and training) say fps= and
    period=: the file without --fps, and a period refusal put in its syntax."""
    from vian_jax.motion import period as P
    from vian_jax.motion.reference_cli import in_this_syntax

    assert reference_main([str(MOUSE17), "--mapping", "head=Nose,rump=Tail base,FL=Front paw tao,RL=Hind paw tao"]) == 2
    err = capsys.readouterr().err
    assert "frame rate unknown" in err and "pass --fps ..." in err and "fps=" not in err, err
    with pytest.raises(KeypointsError, match=r"pass fps=\.\.\."):  # the library (and train) keep their keyword
        load_keypoints(MOUSE17, _mouse_mapping("L"))
    noise = np.random.default_rng(5).normal(size=(400, 2))
    with pytest.raises(P.PeriodError) as e:
        P.estimate_period(noise, MOUSE_FPS, source=str(MOUSE17), forward=noise)
    text = in_this_syntax(str(e.value))
    assert "pass --period 0." in text and "period=" not in text, text
    assert in_this_syntax("exchange mapping.FR and mapping.FL, or pick the frames with frames=START:STOP") == (
        "exchange FR and FL in --mapping, or pick the frames with --frames START:STOP")
    assert in_this_syntax("swap them: mapping.head=a mapping.rump=b") == "swap them: --mapping head=a,rump=b"
    assert in_this_syntax("pass skip_bad_rows=true to leave them out") == "pass --skip-bad-rows to leave them out"


@needs_mouse
def test_reference_command_without_out_summarizes_and_warns_in_one_line_each():
    """Mouse15 (a gap and a filled foot: two warnings) and Mouse17 mapped as FR/RR (a gait warning the
    summary shows): no --out needed, nothing written; each warning one `[vian_jax] warning:` line,
    once, none repeating a summary line, none after the last line."""
    import subprocess
    import sys

    for path, side, said in ((MOUSE15, "R", 2), (MOUSE17, "R", 0)):
        m = ",".join(f"{r}={p}" for r, p in _mouse_mapping(side).items())
        proc = subprocess.run([sys.executable, "-m", "vian_jax.reference", str(path), "--fps", "100", "--mapping", m],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=300,
                              cwd=Path(__file__).resolve().parents[1],
                              env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
        out = proc.stdout.splitlines()
        assert proc.returncode == 0, proc.stdout[-3000:]
        warned = [k for k, line in enumerate(out) if line.startswith("[vian_jax] warning: ")]
        assert len(warned) == said and len({out[k] for k in warned}) == said, proc.stdout
        assert "Warning:" not in proc.stdout and "warnings.warn" not in proc.stdout  # no Python warning lines
        summary = next(k for k, line in enumerate(out) if "gait reference" in line)
        assert all(k < summary for k in warned)  # before the reference's summary, never after the last line
        if path == MOUSE17:  # the gait warning: in the summary, once
            assert sum("ends its forward swing" in line for line in out) == 1
        assert out[-1] == "  no --out given: the reference is not written (add --out ref.npz to write it)"
