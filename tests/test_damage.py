"""The camera and damage generator (vian_jax.examples.damage) and the accuracy benchmark's smoke run.

The built-in gaits need no data; the parts that read the dog mocap (docs/data.md) skip without it.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from vian_jax.examples.damage import (
    Damage,
    damage,
    film,
    main,
    preset,
    resample,
    scene_from_example,
    scene_from_mocap,
    steady_segment,
    truth_path,
)
from vian_jax.examples.generate import GAITS
from vian_jax.examples.mocap import PELVIS
from vian_jax.motion.keypoints import body_frame, FEET, load_keypoints, read_dlc

MOCAP = Path(os.environ.get("VIAN_SHARED", Path(__file__).resolve().parents[2] / "shared")) / "data" / "dog_mocap"
needs_mocap = pytest.mark.skipif(not MOCAP.is_dir(), reason=f"dog mocap data not found at {MOCAP} (set VIAN_SHARED; docs/data.md)")
BENCH = Path(__file__).resolve().parents[1] / "experiments" / "bench_gait_accuracy.py"


@pytest.fixture(scope="module")
def trot():
    return scene_from_example("dog_trot")


def _origin_u(xy: np.ndarray) -> np.ndarray:
    return 0.5 * (xy[:, 0, 0] + xy[:, 1, 0])


def test_clean_projection_round_trips_through_the_file(trot, tmp_path):
    clip = damage(trot)
    clean, _, _ = film(trot, trot.camera)
    np.testing.assert_array_equal(clip.xy, clean)  # no damage: the camera's view exactly
    assert clip.likelihood.min() > 0.85 and not clip.labelled
    path = clip.write(tmp_path / "trot.csv")
    kp = load_keypoints(path)
    assert kp.fps == 60.0 and kp.image_size == trot.camera.image_size and kp.mapping_name == "vian"
    np.testing.assert_allclose(kp.xy[:, :, 0], clean[..., 0], atol=1e-3)
    np.testing.assert_allclose(kp.xy[:, :, 1], kp.image_size[1] - clean[..., 1], atol=1e-3)
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["damage"]["damage"] == dataclasses.asdict(Damage())
    # The truth file holds the generator's parameters.
    truth = json.loads(truth_path(path).read_text())
    p = GAITS["dog_trot"]
    assert truth["period_s"] == p.period_s and truth["duty_factor"] == dict(zip(FEET, p.duty_factor))
    assert truth["phase_offsets"] == dict(zip(FEET, p.phase_offsets))
    assert truth["footfall_beats"] == ["FR+RL", "FL+RR"]


def test_track_camera_drifts_and_follow_camera_keeps_the_animal_centred(trot):
    xy_t, _, info_t = film(trot, trot.camera)
    u = _origin_u(xy_t)
    lo, hi = trot.camera.cross_px
    assert abs(u[0] - lo) < 40 and abs(u[-1] - hi) < 40 and info_t["pan_range_deg"] == [0.0, 0.0]
    cam = dataclasses.replace(trot.camera, pan="follow")
    xy_f, _, info_f = film(trot, cam)
    cx = cam.image_size[0] / 2
    assert np.abs(_origin_u(xy_f) - cx).max() < 0.2 * cam.image_size[0]  # off centre by the lag of the pan only
    assert info_f["pan_range_deg"][1] - info_f["pan_range_deg"][0] > 20
    # A fixed tripod sees the animal cross the frame.
    xy_x, _, _ = film(trot, dataclasses.replace(trot.camera, pan="fixed"))
    assert np.ptp(_origin_u(xy_x)) > 400


def test_camera_yaw_foreshortens_and_left_side_mirrors(trot):
    cam = dataclasses.replace(trot.camera, pan="fixed", distance_m=30.0, pixels_per_metre=400.0)
    length = lambda xy: np.median(np.abs(xy[:, 0, 0] - xy[:, 1, 0]))  # noqa: E731
    l0 = length(film(trot, cam)[0])
    l30 = length(film(trot, dataclasses.replace(cam, yaw_deg=30.0))[0])
    assert l30 / l0 == pytest.approx(np.cos(np.radians(30.0)), rel=0.03)
    right, _, _ = film(trot, trot.camera)
    left, depth, _ = film(trot, dataclasses.replace(trot.camera, side="left"))
    assert (_origin_u(left[1:]) < _origin_u(left[:-1])).mean() > 0.9  # walks to the left
    # From the left the left feet are near: on the ground they stand lower in the image.
    assert (depth[:, 3] < depth[:, 2]).all() and left[:, 3, 1].max() > left[:, 2, 1].max() + 1
    assert right[:, 2, 1].max() > right[:, 3, 1].max() + 1


def test_noise_has_the_set_spread(trot):
    clip = damage(trot, dmg=Damage(noise_px=2.0, seed=4))
    clean, _, _ = film(trot, trot.camera)
    assert np.std(clip.xy - clean) == pytest.approx(2.0, rel=0.05)


def test_occlusions_hide_the_far_side_feet_with_low_likelihood(trot):
    clip = damage(trot, dmg=Damage(occlusion_px=25.0, seed=1))
    rep = clip.settings["tracking"]
    crossings = rep["crossing_occlusions"]
    assert crossings and {c["role"] for c in crossings} == {"FL", "RL"}  # the far side from the right
    clean, _, _ = film(trot, trot.camera)
    for c in crossings:
        k = 3 if c["role"] == "FL" else 5
        sl = slice(c["start"], c["stop"])
        assert (clip.likelihood[sl, k] < 0.5).all()
        np.testing.assert_allclose(clip.xy[sl, k], clean[sl, k - 1], atol=12.0)  # reported at the near foot
    assert rep["occluded_fraction"]["FR"] == 0.0 and rep["occluded_fraction"]["FL"] > 0.05
    none = damage(trot, dmg=Damage(seed=1))
    assert none.settings["tracking"]["crossing_occlusions"] == [] and none.likelihood.min() > 0.85


def test_swaps_exchange_a_foot_pair_with_high_likelihood(trot):
    clip = damage(trot, dmg=Damage(n_swaps=4, max_swap=3, seed=2))
    clean, _, _ = film(trot, trot.camera)
    swaps = clip.settings["tracking"]["swaps"]
    assert len(swaps) == 4 and max(s["stop"] - s["start"] for s in swaps) <= 3
    for s in swaps:
        i, j = (2 + FEET.index(r) for r in s["roles"])
        sl = slice(s["start"], s["stop"])
        np.testing.assert_allclose(clip.xy[sl, i], clean[sl, j], atol=1e-9)
        assert (clip.likelihood[sl, [i, j]] >= 0.8).all()
    swapped = np.zeros(clip.xy.shape[0], bool)
    for s in swaps:
        swapped[s["start"] : s["stop"]] = True
    np.testing.assert_array_equal(clip.xy[~swapped], clean[~swapped])


def test_sparse_labelling_writes_labelled_data_whose_image_names_skip_frames(trot, tmp_path):
    dmg = Damage(occlusion_px=25.0, label_every=3, skip_fraction=0.2, seed=5)
    clip = damage(trot, dmg=dmg)
    n = trot.points.shape[0]
    assert clip.labelled and clip.frames[0] == 0 and (clip.frames % 3 == 0).all()
    assert 0.6 * n / 3 < len(clip.frames) < 0.95 * n / 3  # about a fifth of every third frame skipped
    full = damage(trot, dmg=dataclasses.replace(dmg, label_every=0))
    hidden = full.likelihood[clip.frames] < 0.6
    assert hidden.any() and np.isnan(clip.xy[hidden]).all() and np.isfinite(clip.xy[~hidden]).all()
    path = clip.write(tmp_path / "CollectedData_trot.csv")
    table = read_dlc(path)
    assert table.labelled and len(table.index) == len(clip.frames)
    assert table.index[1] == f"labeled-data/trot/img{clip.frames[1]:05d}.png"
    assert [int(Path(i).stem[3:]) for i in table.index] == clip.frames.tolist()


def test_frame_rate_choice_resamples_the_scene(trot):
    half = resample(trot, 30.0)
    assert half.points.shape[0] == (trot.points.shape[0] + 1) // 2
    np.testing.assert_allclose(half.points, trot.points[::2], atol=1e-9)  # the spline passes through the frames
    assert half.truth["period_frames"] == pytest.approx(trot.truth["period_s"] * 30)
    clip = damage(trot, fps=30.0)
    assert clip.fps == 30.0 and clip.xy.shape[0] == half.points.shape[0]


def test_seeded_and_deterministic(trot):
    cam, dmg = preset("all", trot, seed=7)
    a, b = damage(trot, cam, dmg), damage(trot, cam, dmg)
    np.testing.assert_array_equal(a.xy, b.xy)
    assert a.settings == b.settings
    c = damage(trot, cam, dataclasses.replace(dmg, seed=8))
    assert not np.array_equal(c.frames, a.frames) or not np.allclose(c.xy, a.xy, equal_nan=True)


def test_steady_segment_finds_the_walk_between_stops():
    """A synthetic 'dog': still for 1 s, walks at 1 m/s for 4 s, stops: no data needed."""
    T = 360
    m = np.zeros((T, 27, 3))
    z = np.concatenate([np.zeros(60), np.arange(240) / 60.0, np.full(60, 4.0)])
    m[:, :, 2] = z[:, None]
    a, b = steady_segment(m)
    assert 60 <= a <= 80 and 280 <= b <= 300
    m[:, PELVIS, 0] = np.where(np.arange(T) > 180, 0.02 * (np.arange(T) - 180), 0.0)  # turns 45 deg at frame 180
    a2, b2 = steady_segment(m)
    assert b2 - a2 < 200


def test_cli_writes_clip_sidecar_and_truth(tmp_path, capsys):
    out = tmp_path / "horse.csv"
    assert main(["horse_walk", "--out", str(out), "--noise", "2", "--pan", "follow", "--fps", "25", "--seed", "3"]) == 0
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["fps"] == 25.0 and side["image_size"] == [1280, 720]
    assert side["damage"]["damage"]["noise_px"] == 2.0 and side["damage"]["camera"]["pan"] == "follow"
    truth = json.loads(truth_path(out).read_text())
    assert truth["period_s"] == 1.05 and truth["footfall_beats"] == ["FR", "RL", "FL", "RR"]
    assert "period 1.050 s" in capsys.readouterr().out
    kp = load_keypoints(out)
    assert kp.fps == 25.0 and body_frame(kp).facing == 1
    with pytest.raises(SystemExit, match="unknown built-in gait|no such mocap file"):
        main(["nothing_here.txt", "--out", str(tmp_path / "x.csv")])


@needs_mocap
def test_mocap_scene_truth_and_turns(tmp_path):
    from vian_jax.examples.mocap import load_dog_mocap

    m = load_dog_mocap(MOCAP / "dog_walk04_joint_pos.txt")
    scene = scene_from_mocap(m, source="dog_walk04_joint_pos.txt")
    a, b = scene.truth["frames"]
    assert (a, b) == steady_segment(m) and b - a > 250
    t = scene.truth
    assert t["n_cycles"] > 8 and 0.45 < t["period_s"] < 0.55 and t["stride_cv"] < 0.1
    off = t["phase_offsets"]
    assert abs(off["FL"] - 0.5) < 0.05 and abs(off["RR"] - 0.5) < 0.1 and min(off["RL"], 1 - off["RL"]) < 0.1  # a trot
    assert t["footfall_beats"][0] in ("FR", "FR+RL") and len(t["footfall_beats"]) >= 2
    # The ground frame keeps the path's curvature (the pelvis is not pinned to lateral 0).
    assert np.ptp(scene.points[:, 1, 1]) > 0.02
    path = damage(scene, *preset("occlusions", scene)).write(tmp_path / "w04.csv")
    truth = json.loads(truth_path(path).read_text())
    assert set(truth["duty_factor"]) == set(FEET) and truth["frames"] == [a, b]
    assert load_keypoints(path).n_frames == b - a


def _bench():
    spec = importlib.util.spec_from_file_location("bench_gait_accuracy", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_benchmark_smoke_one_clip_one_setting(tmp_path):
    bench = _bench()
    out_json, out_md = tmp_path / "acc.json", tmp_path / "acc.md"
    assert bench.main(["--mocap", str(tmp_path / "none"), "--takes", "dog_trot", "--settings", "clean",
                       "--json", str(out_json), "--md", str(out_md)]) == 0
    res = json.loads(out_json.read_text())
    (row,) = res["rows"]
    assert row["clip"] == "dog_trot" and row["setting"] == "clean" and row["refused"] is None
    assert abs(row["period_err_pct"]) < 5 and set(row["duty_err"]) == set(FEET) and row["phase_err"]["FR"] == 0.0
    md = out_md.read_text()
    assert "| dog_trot | clean |" in md and re.search(r"Measured \d{4}-\d{2}-\d{2} ", md) and res["meta"]["versions"]["commit"]


@needs_mocap
def test_benchmark_lists_takes_and_why_others_do_not_qualify():
    used, rejected = _bench().qualify_takes(MOCAP)
    names = {t["take"] for t in used}
    assert "dog_walk04_joint_pos.txt" in names and all(t["n_cycles"] >= 3 for t in used)
    reasons = {t["take"]: t["reason"] for t in rejected}
    assert "dog_trot_joint_pos.txt" in reasons and "dog_pace_joint_pos.txt" in reasons


def test_stance_figures_on_hand_made_masks():
    """Stance 12 of every 20 frames, FL half a cycle after FR, RR a quarter, RL three quarters."""
    from vian_jax.examples.mocap import stance_figures

    t = np.arange(200)
    start = {"FR": 5, "FL": 15, "RR": 10, "RL": 0}
    masks = {f: ((t - s) % 20) < 12 for f, s in start.items()}
    masks["RL"][53:55] = True  # a 2-frame blip in swing: stance runs under 3 frames are not steps
    g = stance_figures(masks)
    assert g["period_frames"] == 20.0 and g["duty_factor"]["FR"] == 0.6
    assert g["phase_offsets"] == pytest.approx({"FR": 0.0, "FL": 0.5, "RR": 0.25, "RL": 0.75})
    assert g["touchdown_frames"]["FR"] == list(range(5, 200, 20)) and g["stride_cv"] < 0.2


@needs_mocap
def test_mocap_clips_have_the_gaits_they_are_named_for(tmp_path):
    spec = importlib.util.spec_from_file_location("mocap_clips", BENCH.parent / "mocap_clips.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    paths = mod.write_clips(tmp_path, MOCAP)
    assert set(paths) == set(mod.CLIPS) and len(paths) >= 3
    off = {n: json.loads(truth_path(p).read_text())["phase_offsets"] for n, p in paths.items()}
    circ = lambda a, b: abs((a - b + 0.5) % 1.0 - 0.5)  # noqa: E731
    assert circ(off["dog_pace"]["RR"], 0.0) < 0.06 and circ(off["dog_pace"]["FL"], 0.5) < 0.06  # lateral pairs
    assert circ(off["dog_trot_real"]["RL"], 0.0) < 0.12 and circ(off["dog_trot_real"]["FL"], 0.5) < 0.06  # diagonal
    c = off["dog_canter"]
    assert 0 < c["RR"] < c["RL"] < c["FL"] < 1  # FR -> RR -> RL -> FL: no pair strikes together
    side = json.loads(paths["dog_pace"].with_suffix(".json").read_text())
    assert side["damage"]["camera"]["pan"] == "follow" and side["damage"]["damage"]["noise_px"] > 0
    assert mod.train_command(paths["dog_pace"], 60.0).endswith("dog_pace.csv mapping=vian fps=60")
