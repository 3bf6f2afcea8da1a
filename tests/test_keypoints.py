"""Keypoint reading, mapping, cleaning, body frame, errors and video overlay (vian_jax.motion.keypoints)."""

from __future__ import annotations

import json
import math
import sys
import warnings

import numpy as np
import pytest

from vian_jax.motion.keypoints import (
    ROLES,
    KeypointsError,
    KeypointsWarning,
    apply_likelihood_cutoff,
    body_angle,
    body_frame,
    fix_pair_swaps,
    flip_y,
    interpolate_gaps,
    load_keypoints,
    mask_non_finite,
    read_dlc,
    to_body_frame,
    unwrap_angle,
    video_info,
    write_dlc_csv,
    write_overlay,
)

VIAN_PARTS = ["head", "rump", "front_right_foot", "front_left_foot", "rear_right_foot", "rear_left_foot"]
SA_ROLES = ["nose", "tail_base", "front_right_paw", "front_left_paw", "back_right_paw", "back_left_paw"]
H10_ROLES = ["Nose", "Ischium", "Offfrontfoot", "Nearfrontfoot", "Offhindfoot", "Nearhindfoot"]


def walker(T: int = 40, facing: int = 1) -> np.ndarray:
    """(T, 6, 2) image coordinates (y down) of a simple side-view walker, ROLES order."""
    t = np.arange(T)
    cx = 200 + facing * 3.0 * t
    xy = np.zeros((T, 6, 2))
    xy[:, 0] = np.stack([cx + facing * 100, np.full(T, 200.0)], -1)  # head
    xy[:, 1] = np.stack([cx - facing * 100, np.full(T, 210.0)], -1)  # rump
    for k, (dx, ph) in enumerate([(70, 0.0), (60, np.pi), (-70, np.pi), (-80, 0.0)]):
        xy[:, 2 + k, 0] = cx + facing * (dx + 20 * np.sin(2 * np.pi * t / 20 + ph))
        xy[:, 2 + k, 1] = 400 - np.clip(15 * np.sin(2 * np.pi * t / 20 + ph), 0, None)
    return xy


def write_walker(path, role_names=VIAN_PARTS, extra=(), facing=1, T=40, fps=30.0, image_size=(640, 480)):
    """Write the walker with body parts `role_names` (ROLES order; None leaves a role out) plus
    `extra` parts (near the head). Returns (path, walker xy)."""
    xy = walker(T, facing)
    cols = [xy[:, k] for k, n in enumerate(role_names) if n is not None] + [xy[:, 0] + 7.0 for _ in extra]
    parts = [n for n in role_names if n is not None] + list(extra)
    data = np.stack(cols, axis=1)
    return write_dlc_csv(path, data, np.full(data.shape[:2], 0.95), parts, fps=fps, image_size=image_size), xy


# ---------------------------------------------------------------------------------------------- #
# Formats


def test_single_animal_csv_roundtrip_and_y_flip(tmp_path):
    path, xy = write_walker(tmp_path / "clip.csv")
    text = path.read_text().splitlines()
    assert text[0].startswith("scorer,DLC_")
    assert text[1].startswith("bodyparts,head,head,head,rump")
    assert text[2].startswith("coords,x,y,likelihood,x,y,likelihood")
    assert text[3].startswith("0,")
    kp = load_keypoints(path)
    assert kp.mapping_name == "vian" and kp.mapping["FR"] == "front_right_foot"
    assert kp.fps == 30.0 and kp.image_size == (640, 480) and kp.y_flip_ref == 480.0
    np.testing.assert_allclose(kp.xy[..., 0], xy[..., 0], atol=1e-3)
    np.testing.assert_allclose(kp.xy[..., 1], 480.0 - xy[..., 1], atol=1e-3)
    assert kp.xy.shape == (40, 6, 2) and kp.likelihood.shape == (40, 6)
    assert all(v == 0.0 for v in kp.missing_fraction.values())
    np.testing.assert_allclose(kp.t[:3], [0, 1 / 30, 2 / 30])


def test_y_flip_without_image_height_uses_max_confident_y(tmp_path):
    xy = walker()
    lik = np.full((40, 6), 0.9)
    xy[5, 2, 1] = 479.0
    lik[5, 2] = 0.1  # a low-likelihood outlier must not define the flip
    path = write_dlc_csv(tmp_path / "c.csv", xy, lik, VIAN_PARTS)
    kp = load_keypoints(path, fps=25)
    assert kp.image_size is None
    assert kp.y_flip_ref == pytest.approx(400.0, abs=1e-3)
    assert np.nanmin(kp.xy[..., 1]) == pytest.approx(0.0, abs=1e-3)
    kp2 = load_keypoints(path, fps=25, image_height=500)
    assert kp2.y_flip_ref == 500.0


def test_builtin_mappings_detected(tmp_path):
    p_sa, xy = write_walker(tmp_path / "sa.csv", SA_ROLES, extra=["neck_base", "back_end", "upper_jaw"])
    kp = load_keypoints(p_sa)
    assert kp.mapping_name == "superanimal_quadruped"
    assert kp.mapping == {
        "head": "nose", "rump": "tail_base", "FR": "front_right_paw", "FL": "front_left_paw",
        "RR": "back_right_paw", "RL": "back_left_paw",
    }
    np.testing.assert_allclose(kp.xy[:, 2, 0], xy[:, 2, 0], atol=1e-3)
    p_h, _ = write_walker(tmp_path / "h10.csv", H10_ROLES, extra=["Eye", "Wither", "Hip"])
    kp = load_keypoints(p_h)
    assert kp.mapping_name == "horse10"
    assert kp.mapping["FR"] == "Offfrontfoot" and kp.mapping["RL"] == "Nearhindfoot"
    assert kp.mapping["head"] == "Nose" and kp.mapping["rump"] == "Ischium"
    # Explicit mapping by name and by dict (with alternates), case-insensitive match.
    kp = load_keypoints(p_h, "horse10")
    assert kp.mapping_name == "horse10"
    custom = {"head": ["snout", "eye"], "rump": "ischium", "FR": "Offfrontfoot", "FL": "Nearfrontfoot",
              "RR": "Offhindfoot", "RL": "Nearhindfoot"}
    kp = load_keypoints(p_h, custom)
    assert kp.mapping_name == "custom" and kp.mapping["head"] == "Eye" and kp.mapping["rump"] == "Ischium"


def test_superanimal_head_alternate(tmp_path):
    path, xy = write_walker(tmp_path / "sa.csv", [None] + SA_ROLES[1:], extra=["neck_base"])
    kp = load_keypoints(path)
    assert kp.mapping_name == "superanimal_quadruped" and kp.mapping["head"] == "neck_base"
    np.testing.assert_allclose(kp.xy[:, 0, 0], xy[:, 0, 0] + 7.0, atol=1e-3)


def test_multi_animal_csv(tmp_path):
    a, b = walker(), walker() + 50.0
    xy = np.stack([a, b], axis=1)
    lik = np.ones((40, 2, 6))
    xy[10:12, 0, 3] = np.nan  # maDLC: NaN coordinates with likelihood 1
    path = write_dlc_csv(tmp_path / "ma.csv", xy, lik, VIAN_PARTS, individuals=["dog1", "dog2"], fps=30)
    lines = path.read_text().splitlines()
    assert lines[1].startswith("individuals,dog1,dog1,dog1")
    with pytest.raises(KeypointsError, match=r"several individuals \['dog1', 'dog2'\]"):
        load_keypoints(path)
    with pytest.raises(KeypointsError, match=r"unknown individual 'cat'.*\['dog1', 'dog2'\]"):
        load_keypoints(path, individual="cat")
    kp = load_keypoints(path, individual="dog1", image_height=480)
    assert kp.individual == "dog1"
    assert kp.interpolated[10:12, 3].all() and not kp.interpolated[:10].any()
    expect = 480 - (a[9, 3, 1] + (a[12, 3, 1] - a[9, 3, 1]) * np.array([1, 2]) / 3)
    np.testing.assert_allclose(kp.xy[10:12, 3, 1], expect, atol=2e-3)
    kp2 = load_keypoints(path, individual="dog2", image_height=480)
    np.testing.assert_allclose(kp2.xy[:, 0, 0], b[:, 0, 0], atol=1e-3)


def test_labelled_data_three_index_columns(tmp_path):
    xy = walker(12)
    rows = [
        "scorer,,," + ",".join(["Ann"] * 12),
        "bodyparts,,," + ",".join(p for p in VIAN_PARTS for _ in range(2)),
        "coords,,," + ",".join(["x", "y"] * 6),
    ]
    for t in range(12):
        cells = [f"{v:.2f}" for v in xy[t].ravel()]
        if t == 4:
            cells[4:6] = ["", ""]  # FR not labelled in this image
        rows.append(f"labeled-data,walk,img{t:03d}.png," + ",".join(cells))
    path = tmp_path / "CollectedData_Ann.csv"
    path.write_text("\n".join(rows) + "\n")
    table = read_dlc(path)
    assert table.labelled and table.index[0] == "labeled-data/walk/img000.png"
    kp = load_keypoints(path, fps=10, image_height=480)
    assert kp.likelihood[4, 2] == 0.0 and kp.likelihood[3, 2] == 1.0
    assert kp.interpolated[4, 2]
    np.testing.assert_allclose(kp.xy[4, 2], 0.5 * (kp.xy[3, 2] + kp.xy[5, 2]))
    np.testing.assert_allclose(kp.xy[0, 0], [xy[0, 0, 0], 480 - xy[0, 0, 1]], atol=0.01)


def test_labelled_data_one_index_column(tmp_path):
    xy = walker(12)
    rows = [
        "scorer," + ",".join(["Ann"] * 12),
        "bodyparts," + ",".join(p for p in VIAN_PARTS for _ in range(2)),
        "coords," + ",".join(["x", "y"] * 6),
    ]
    rows += [f"labeled-data/walk/img{t:03d}.png," + ",".join(f"{v:.2f}" for v in xy[t].ravel()) for t in range(12)]
    path = tmp_path / "CollectedData_Ann.csv"
    path.write_text("\n".join(rows) + "\n")
    kp = load_keypoints(path, fps=10)
    assert kp.n_frames == 12 and kp.index[1] == "labeled-data/walk/img001.png"


def test_h5_matches_csv(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("tables")
    xy = walker()
    lik = np.full((40, 6), 0.9)
    lik[7, 4] = 0.1
    csv_path = write_dlc_csv(tmp_path / "c.csv", xy, lik, VIAN_PARTS, fps=30, image_size=(640, 480))
    cols = pd.MultiIndex.from_product(
        [["DLC_resnet50_test"], VIAN_PARTS, ["x", "y", "likelihood"]], names=["scorer", "bodyparts", "coords"]
    )
    data = np.concatenate([xy, lik[..., None]], axis=-1).reshape(40, -1)
    h5 = tmp_path / "c.h5"
    pd.DataFrame(data, columns=cols).to_hdf(h5, key="df_with_missing", mode="w")
    (tmp_path / "c.json").write_text(json.dumps({"fps": 30, "image_size": [640, 480]}))
    a, b = load_keypoints(csv_path), load_keypoints(h5)
    np.testing.assert_allclose(a.xy, b.xy, atol=1e-3)
    np.testing.assert_allclose(a.likelihood, b.likelihood, atol=1e-4)
    assert b.interpolated[7, 4]


def test_h5_without_pytables_names_the_extra(tmp_path, monkeypatch):
    h5 = tmp_path / "c.h5"
    h5.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 100)  # the HDF5 signature, so PyTables is asked
    monkeypatch.setitem(sys.modules, "tables", None)  # import tables -> ImportError
    with pytest.raises(KeypointsError, match=r'pip install "vian_jax\[h5\]"') as e:
        load_keypoints(h5, fps=30)
    assert str(h5) in str(e.value)


# ---------------------------------------------------------------------------------------------- #
# Cleaning steps


def test_apply_likelihood_cutoff_and_mask_non_finite():
    xy = np.arange(12.0).reshape(3, 2, 2)
    lik = np.array([[0.9, 0.59], [0.6, np.nan], [1.0, 1.0]])
    out = apply_likelihood_cutoff(xy, lik, 0.6)
    assert np.isnan(out[0, 1]).all() and np.isnan(out[1, 1]).all()
    np.testing.assert_array_equal(out[1, 0], xy[1, 0])
    xy2 = xy.copy()
    xy2[2, 0, 1] = np.nan
    out2 = mask_non_finite(xy2)
    assert np.isnan(out2[2, 0]).all() and np.isfinite(out2[2, 1]).all()
    assert np.isfinite(xy).all()  # inputs untouched


def test_interpolate_gaps_hand_values():
    x = np.array([0.0, np.nan, np.nan, 3.0, np.nan, 5.0, np.nan, np.nan, np.nan, 9.0, np.nan])
    xy = np.stack([x, 2 * x], -1)[:, None, :]
    out, filled, gaps = interpolate_gaps(xy, max_gap=2, roles=["FR"])
    np.testing.assert_allclose(out[:6, 0, 0], [0, 1, 2, 3, 4, 5])
    np.testing.assert_allclose(out[1:3, 0, 1], [2, 4])
    assert np.isnan(out[6:9, 0]).all() and np.isnan(out[10, 0]).all()
    assert filled[:, 0].tolist() == [False, True, True, False, True] + [False] * 6
    assert [(g.role, g.start, g.stop) for g in gaps] == [("FR", 6, 9), ("FR", 10, 11)]


def test_flip_y_is_its_own_inverse():
    xy = np.array([[[3.0, 10.0], [4.0, 470.0]]])
    up = flip_y(xy, 480)
    np.testing.assert_array_equal(up[0, :, 1], [470.0, 10.0])
    np.testing.assert_array_equal(up[..., 0], xy[..., 0])
    np.testing.assert_array_equal(flip_y(up, 480), xy)


def test_fix_pair_swaps_undoes_short_swaps_only():
    T = 30
    t = np.arange(T, dtype=float)
    xy = np.zeros((T, 2, 2))
    xy[:, 0] = np.stack([10 * t, np.zeros(T)], -1)
    xy[:, 1] = np.stack([300 - 5 * t, np.full(T, 50.0)], -1)
    bad = xy.copy()
    bad[[8, 20, 21]] = bad[[8, 20, 21]][:, ::-1]
    out, swaps = fix_pair_swaps(bad, [(0, 1)], min_px=10.0, roles=["FR", "FL"])
    np.testing.assert_array_equal(out, xy)
    assert [(s.roles, s.start, s.stop) for s in swaps] == [(("FR", "FL"), 8, 9), (("FR", "FL"), 20, 22)]
    # Clean, fast but smooth motion is left alone.
    out2, swaps2 = fix_pair_swaps(xy, [(0, 1)], min_px=10.0)
    assert swaps2 == () and np.array_equal(out2, xy)


def test_load_undoes_swaps_and_reports_long_gaps(tmp_path):
    xy = walker()
    lik = np.full((40, 6), 0.95)
    xy[15, [2, 3]] = xy[15, [3, 2]]
    lik[20:30, 4] = 0.1  # 10 frames of RR lost
    path = write_dlc_csv(tmp_path / "c.csv", xy, lik, VIAN_PARTS, fps=30, image_size=(640, 480))
    with pytest.warns(KeypointsWarning, match=r"RR\[20:30\]"):
        kp = load_keypoints(path)
    assert [(s.roles, s.start, s.stop) for s in kp.swaps] == [(("FR", "FL"), 15, 16)]
    np.testing.assert_allclose(kp.xy[15, 2, 0], walker()[15, 2, 0], atol=1e-3)
    assert [(g.role, g.start, g.stop) for g in kp.gaps] == [("RR", 20, 30)]
    assert kp.missing_fraction["RR"] == pytest.approx(0.25)
    assert np.isnan(kp.xy[20:30, 4]).all()
    assert kp.complete_span() == slice(0, 20)
    assert "RR[20:30]" in kp.summary()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kp2 = load_keypoints(path, max_gap=10, fix_swaps=False)
    assert kp2.swaps == () and np.isfinite(kp2.xy).all()


# ---------------------------------------------------------------------------------------------- #
# Body frame (paper equations)


def test_body_angle_hand_values():
    assert body_angle(np.array([3.0, 4.0]), np.array([0.0, 0.0])) == pytest.approx(math.atan2(4, 3))
    assert body_angle(np.array([10.0, 12.0]), np.array([2.0, 4.0])) == pytest.approx(math.pi / 4)
    # Head left of and below the rump: third quadrant, kept by atan2.
    assert body_angle(np.array([-1.0, -1.0]), np.array([0.0, 0.0])) == pytest.approx(-3 * math.pi / 4)
    b = body_angle(np.array([[1.0, 0.0], [0.0, 2.0]]), np.zeros((2, 2)))
    np.testing.assert_allclose(b, [0.0, math.pi / 2])


def test_to_body_frame_hand_values():
    # (5, 3) relative to origin (1, 1) is (4, 2); beta = 30 deg:
    # x_b = 4 cos30 + 2 sin30 = 4.4641016, y_b = 2 cos30 - 4 sin30 = -0.2679492.
    out = to_body_frame(np.array([5.0, 3.0]), np.array([1.0, 1.0]), math.radians(30))
    np.testing.assert_allclose(out, [4.4641016, -0.2679492], atol=1e-7)
    # beta = 90 deg: (1, 0) -> (0, -1); (0, 1) -> (1, 0).
    out = to_body_frame(np.array([[1.0, 0.0], [0.0, 1.0]]), np.zeros(2), math.pi / 2)
    np.testing.assert_allclose(out, [[0.0, -1.0], [1.0, 0.0]], atol=1e-12)
    # Broadcasting (T, 4, 2) feet against (T, 1, 2) origins and (T, 1) angles; lengths kept.
    rng = np.random.default_rng(0)
    feet, org, beta = rng.normal(size=(5, 4, 2)), rng.normal(size=(5, 1, 2)), rng.normal(size=(5, 1))
    out = to_body_frame(feet, org, beta)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), np.linalg.norm(feet - org, axis=-1))


def test_body_frame_facing_left_is_mirrored(tmp_path):
    pr, _ = write_walker(tmp_path / "right.csv", facing=1)
    pl, _ = write_walker(tmp_path / "left.csv", facing=-1)
    right, left = body_frame(load_keypoints(pr)), body_frame(load_keypoints(pl))
    assert right.facing == 1 and left.facing == -1
    # head (y 200 image) is 10 px above the rump (210), 200 px apart: beta = atan2(10, 200) either way.
    np.testing.assert_allclose(right.beta, math.atan2(10, 200), atol=1e-4)
    np.testing.assert_allclose(left.beta, math.atan2(10, 200), atol=1e-4)
    np.testing.assert_allclose(left.feet, right.feet, atol=1e-3)
    assert right.body_length == pytest.approx(math.hypot(200, 10), abs=1e-3)
    # Fore feet ahead of the origin, hind feet behind, all below it.
    assert (right.feet[:, :2, 0] > 0).all() and (right.feet[:, 2:, 0] < 0).all()
    assert (right.feet[..., 1] < 0).all()
    np.testing.assert_allclose(right.t, np.arange(40) / 30)


def test_unwrap_angle_full_turn_and_nan():
    a = np.linspace(0, 2 * np.pi, 50)
    wrapped = np.arctan2(np.sin(a), np.cos(a))
    wrapped[10] = np.nan
    out = unwrap_angle(wrapped)
    assert np.isnan(out[10])
    np.testing.assert_allclose(np.delete(out, 10), np.delete(a, 10), atol=1e-9)


# ---------------------------------------------------------------------------------------------- #
# Errors


def test_error_unknown_format(tmp_path):
    p = tmp_path / "points.txt"
    p.write_text("1,2,3\n")
    with pytest.raises(KeypointsError, match=r"points\.txt.*unknown keypoint file format"):
        load_keypoints(p, fps=30)
    p = tmp_path / "points.csv"
    p.write_text("frame,x,y\n0,1,2\n")
    with pytest.raises(KeypointsError, match=r"points\.csv: unknown format.*'scorer'"):
        load_keypoints(p, fps=30)
    with pytest.raises(KeypointsError, match="no such file"):
        load_keypoints(tmp_path / "absent.csv", fps=30)


def test_error_missing_body_part_lists_file_parts(tmp_path):
    parts = VIAN_PARTS[:5] + ["tail"]
    xy = walker()
    path = write_dlc_csv(tmp_path / "c.csv", xy, np.ones((40, 6)), parts, fps=30)
    with pytest.raises(KeypointsError, match=r"c\.csv: no built-in body-part mapping fits.*vian lacks \['RL'\].*'tail'"):
        load_keypoints(path)
    with pytest.raises(KeypointsError, match=r"missing body part for role 'RL'.*rear_left_foot.*body parts \['head'"):
        load_keypoints(path, "vian")
    with pytest.raises(KeypointsError, match="unknown mapping 'zebra'"):
        load_keypoints(path, "zebra")
    with pytest.raises(KeypointsError, match=r"mapping maps no hind foot \(RR or RL\)"):
        load_keypoints(path, {r: p for r, p in zip(ROLES[:4], parts)})
    with pytest.raises(KeypointsError, match=r"mapping lacks roles \['rump'\]"):
        load_keypoints(path, {r: p for r, p in zip(ROLES, parts) if r != "rump"})


def test_error_too_few_frames(tmp_path):
    path = write_dlc_csv(tmp_path / "c.csv", walker(5), np.ones((5, 6)), VIAN_PARTS, fps=30)
    with pytest.raises(KeypointsError, match=r"c\.csv: too few frames: 5"):
        load_keypoints(path)


def test_error_foot_missing_in_most_frames(tmp_path):
    lik = np.full((40, 6), 0.9)
    lik[::3, 5] = 0.2
    lik[1::3, 5] = 0.2  # RL confident in one frame of three: 67 % missing, gaps of 2 frames
    path = write_dlc_csv(tmp_path / "c.csv", walker(), lik, VIAN_PARTS, fps=30)
    with pytest.warns(KeypointsWarning, match=r"RL\[0:2\], RL\[39:40\]"):
        kp = load_keypoints(path)  # interior gaps are filled, the ends cannot be
    assert kp.missing_fraction["RL"] == pytest.approx(3 / 40)
    with pytest.raises(KeypointsError, match=r"c\.csv: RL \(rear_left_foot\) missing in 68% of frames"):
        load_keypoints(path, max_gap=1)


def test_error_no_fps_and_bad_cells(tmp_path):
    path = write_dlc_csv(tmp_path / "c.csv", walker(), np.ones((40, 6)), VIAN_PARTS)
    with pytest.raises(KeypointsError, match=r"c\.csv: frame rate unknown.*pass fps="):
        load_keypoints(path)
    text = path.read_text().splitlines()
    text[5] = text[5].replace(text[5].split(",")[2], "abc", 1)
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(KeypointsError, match=r"row 6, column 3: 'abc' is not a number"):
        load_keypoints(path, fps=30)


def test_error_individual_on_single_animal_file(tmp_path):
    path, _ = write_walker(tmp_path / "c.csv")
    with pytest.raises(KeypointsError, match="single-animal file"):
        load_keypoints(path, individual="dog1")


# ---------------------------------------------------------------------------------------------- #
# Video


def _make_video(path, n=36, size=(160, 120), fps=12.0):
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    assert w.isOpened()
    for i in range(n):
        frame = np.full((size[1], size[0], 3), 40, np.uint8)
        cv2.rectangle(frame, (i, 10), (i + 10, 20), (0, 255, 0), -1)
        w.write(frame)
    w.release()


def test_video_info_and_overlay(tmp_path):
    import cv2

    video = tmp_path / "v.mp4"
    _make_video(video)
    fps, w, h, n = video_info(video)
    assert (w, h, n) == (160, 120, 36) and fps == pytest.approx(12.0)
    T = 36
    xy = np.zeros((T, 6, 2))
    xy[:, :, 0] = 20 + 20 * np.arange(6)[None, :]
    xy[:, :, 1] = 60.0
    xy[:, 0, 1] = 30.0  # head drawn at image row 30
    path = write_dlc_csv(tmp_path / "v.csv", xy, np.ones((T, 6)), VIAN_PARTS, fps=12, image_size=(160, 120))
    kp = load_keypoints(path)
    out = write_overlay(video, kp, tmp_path / "overlay.mp4")
    assert video_info(out)[1:] == (160, 120, 36)
    cap = cv2.VideoCapture(str(out))
    ok, frame = cap.read()
    cap.release()
    assert ok
    # The head (white disc) at (20, 30) in image coordinates, i.e. y flipped back; background is 40.
    assert frame[30, 20].mean() > 180
    assert frame[120 - 30, 20].mean() < 100  # not at the unflipped position
    # RR (index 4, orange-ish BGR (0, 165, 255)) at (100, 60): red channel high, blue low.
    assert frame[60, 100, 2] > 180 and frame[60, 100, 0] < 100
    # Without a video: a black canvas of the keypoints' image size.
    out2 = write_overlay(None, kp, tmp_path / "canvas.mp4")
    assert video_info(out2)[1:] == (160, 120, 36)


def test_overlay_starts_at_the_files_first_frame(tmp_path):
    """A video-analysis file whose frame index starts at 10 is drawn on the video from frame 10 on."""
    import cv2

    video = tmp_path / "v.mp4"
    _make_video(video)  # frame i shows a green square at x = i..i+10, rows 10..20
    T = 20
    xy = np.zeros((T, 6, 2))
    xy[:, :, 0] = 20 + 20 * np.arange(6)[None, :]
    xy[:, :, 1] = 90.0
    path = write_dlc_csv(tmp_path / "v.csv", xy, np.ones((T, 6)), VIAN_PARTS, fps=12, image_size=(160, 120))
    lines = path.read_text().splitlines()
    n_header = 3
    lines[n_header:] = [f"{10 + i}," + row.split(",", 1)[1] for i, row in enumerate(lines[n_header:])]
    path.write_text("\n".join(lines) + "\n")
    kp = load_keypoints(path)
    assert kp.first_frame == 10
    out = write_overlay(video, kp, tmp_path / "overlay.mp4", label=False)
    cap = cv2.VideoCapture(str(out))
    ok, frame = cap.read()
    cap.release()
    assert ok
    assert frame[15, 15, 1] > 150  # the square of video frame 10 (x = 10..20)
    assert frame[15, 3, 1] < 100  # not that of video frame 0 (x = 0..10)


def test_video_errors(tmp_path):
    with pytest.raises(KeypointsError, match="no such video"):
        video_info(tmp_path / "none.mp4")
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00" * 100)
    with pytest.raises(KeypointsError, match="bad.mp4"):
        video_info(bad)


# ---------------------------------------------------------------------------------------------- #
# Frame numbers from the file, strict parsing, bad paths (issue: any DeepLabCut file a user brings)


def _labelled_rows(xy, frames, style):
    """DeepLabCut labelled-data CSV lines for `xy[frames]` in one of its three index styles."""
    n_idx = 3 if style == "three" else 1
    pad = "," * n_idx
    rows = [
        "scorer" + pad + ",".join(["Ann"] * 12),
        "bodyparts" + pad + ",".join(p for p in VIAN_PARTS for _ in range(2)),
        "coords" + pad + ",".join(["x", "y"] * 6),
    ]
    for t in frames:
        name = {"one": f"labeled-data/walk/img{t:04d}.png", "three": f"labeled-data,walk,img{t:03d}.png",
                "horse10": f"labeled-data/BrownHorseintoshadow/{t:04d}.png"}[style]
        rows.append(name + "," + ",".join(f"{v:.3f}" for v in xy[t].ravel()))
    return rows


@pytest.mark.parametrize("style", ["one", "three", "horse10"])
def test_labelled_data_rows_sit_at_their_image_numbers(tmp_path, style):
    first = 231 if style == "horse10" else 0  # Horse-10's numbers start mid-video
    xy = np.concatenate([np.zeros((first, 6, 2)), walker(60)])  # frame f of the video is xy[f]
    frames = [first + t for t in range(60) if t % 5 != 3 and t not in (20, 21)]  # images not labelled
    path = tmp_path / "CollectedData_Ann.csv"
    path.write_text("\n".join(_labelled_rows(xy, frames, style)) + "\n")
    kp = load_keypoints(path, fps=10, image_height=480)
    span = frames[-1] - frames[0] + 1
    assert kp.n_frames == span and kp.first_frame == frames[0]
    k = np.asarray(frames) - frames[0]
    np.testing.assert_allclose(kp.xy[k, 0, 0], xy[frames, 0, 0], atol=1e-3)  # each row at its frame
    gaps = np.setdiff1d(np.arange(span), k)
    assert gaps.size == span - len(frames) and (kp.likelihood[gaps] == 0).all() and kp.interpolated[gaps].all()
    np.testing.assert_allclose(kp.t[k[-1]], (frames[-1] - frames[0]) / 10)
    assert f"{len(frames)} of {span} frames labelled" in kp.summary()


def test_video_analysis_file_keeps_its_frame_index(tmp_path):
    path = write_dlc_csv(tmp_path / "v.csv", walker(), np.full((40, 6), 0.9), VIAN_PARTS, fps=30)
    lines = path.read_text().splitlines()
    body = [line for i, line in enumerate(lines[3:]) if i != 5]  # frame 5 not in the file
    body = [f"{100 + int(line.split(',')[0])}," + line.split(",", 1)[1] for line in body]  # numbered from 100
    path.write_text("\n".join(lines[:3] + body) + "\n")
    kp = load_keypoints(path, image_height=480)
    assert kp.first_frame == 100 and kp.n_frames == 40
    assert kp.likelihood[5].max() == 0 and kp.interpolated[5].all()
    np.testing.assert_allclose(kp.xy[6, 2, 0], walker()[6, 2, 0], atol=1e-3)
    assert "39 of 40 frames in the file" in kp.summary()


@pytest.mark.parametrize("swap, match", [((5, 4), r"line 8 .*frame 104.* after line 7 .*frame 105"),
                                         ((5, 5), r"line 8 .*frame 105.* after line 7 .*frame 105")])
def test_frame_numbers_not_increasing_are_an_error(tmp_path, swap, match):
    path = write_dlc_csv(tmp_path / "v.csv", walker(), np.full((40, 6), 0.9), VIAN_PARTS, fps=30)
    lines = path.read_text().splitlines()
    body = [f"{100 + int(line.split(',')[0])}," + line.split(",", 1)[1] for line in lines[3:]]
    for i, f in zip((3, 4), swap):  # lines 7 and 8 of the file
        body[i] = f"{100 + f}," + body[i].split(",", 1)[1]
    path.write_text("\n".join(lines[:3] + body) + "\n")
    with pytest.raises(KeypointsError, match=r"v\.csv: frame numbers must increase.*" + match):
        load_keypoints(path)


def _damaged(tmp_path, edit):
    """The walker as a video-analysis CSV with `edit(cells)` applied to file line 11 (frame 7)."""
    path = write_dlc_csv(tmp_path / "c.csv", walker(), np.full((40, 6), 0.9), VIAN_PARTS, fps=30)
    lines = path.read_text().splitlines()
    cells = lines[10].split(",")
    lines[10] = ",".join(edit(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    "edit, n",
    [(lambda c: c[:5] + c[6:], 18), (lambda c: c + ["0.5"], 20), (lambda c: c[:-1], 18)],
    ids=["cell missing in the middle", "row too long", "row too short"],
)
def test_row_with_wrong_cell_count_is_an_error_naming_the_line(tmp_path, edit, n):
    path = _damaged(tmp_path, edit)
    with pytest.raises(KeypointsError, match=rf"c\.csv: line 11 has {n} cells, the header 19.*skip_bad_rows"):
        load_keypoints(path)


def test_skip_bad_rows_turns_the_row_into_a_gap_and_reports_it(tmp_path):
    path = _damaged(tmp_path, lambda c: c[:5] + c[6:])
    with pytest.warns(KeypointsWarning, match=r"c\.csv: skipped 1 row.*line 11"):
        kp = load_keypoints(path, skip_bad_rows=True)
    assert kp.n_frames == 40 and kp.skipped_lines == (11,)
    assert kp.likelihood[7].max() == 0 and kp.interpolated[7].all()
    np.testing.assert_allclose(kp.xy[8, 3, 0], walker()[8, 3, 0], atol=1e-3)  # no row shifted
    assert "skipped rows (cell count): line 11" in kp.summary()


def test_duplicate_body_part_columns_are_an_error(tmp_path):
    path = write_dlc_csv(tmp_path / "c.csv", walker(), np.full((40, 6), 0.9), VIAN_PARTS, fps=30)
    lines = path.read_text().splitlines()
    lines[1] = lines[1].replace("rump", "head")
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(KeypointsError, match=r"c\.csv: columns 2 and 5 are both \('head', 'x'\)"):
        load_keypoints(path)


def test_bad_paths_are_one_line_errors(tmp_path):
    (tmp_path / "x.csv").mkdir()
    with pytest.raises(KeypointsError, match=r"x\.csv: is a directory; expected a DeepLabCut \.csv or \.h5 file"):
        load_keypoints(tmp_path / "x.csv", fps=30)
    fake = tmp_path / "fake.h5"
    fake.write_text("scorer,DLC\nbodyparts,head\ncoords,x\n0,1\n")
    with pytest.raises(KeypointsError, match=r"fake\.h5: not an HDF5 file \(it starts with 'scorer,DLC"):
        load_keypoints(fake, fps=30)
    for name in ("empty.csv", "empty.h5"):
        (tmp_path / name).write_bytes(b"")
        with pytest.raises(KeypointsError, match=rf"{name}: the file is empty"):
            load_keypoints(tmp_path / name, fps=30)


def test_fps_and_period_bounds_name_where_the_fps_came_from(tmp_path):
    path, _ = write_walker(tmp_path / "c.csv")
    with pytest.raises(KeypointsError, match=r"c\.csv: fps 1e-09 \(the fps argument\) is outside 1 to 1000 Hz"):
        load_keypoints(path, fps=1e-9)
    (tmp_path / "c.json").write_text(json.dumps({"fps": 5000}))
    with pytest.raises(KeypointsError, match=r"fps 5000 \(from .*c\.json\) is outside 1 to 1000 Hz"):
        load_keypoints(path)
    for bad, match in (({"likelihood_cutoff": 1.5}, r"likelihood_cutoff=1\.5: expected a likelihood in \[0, 1\]"),
                       ({"max_gap": -1}, r"max_gap=-1: expected a whole number"),
                       ({"image_height": 0}, r"image_height=0: expected a height > 0")):
        with pytest.raises(KeypointsError, match=match):
            load_keypoints(path, fps=30, **bad)
    kp = load_keypoints(path, fps=2)
    kp.check_gait_period(1.0)
    with pytest.raises(KeypointsError, match=r"c\.csv: a gait period of 30 s .*at 2 fps \(the fps argument\).*0\.05 to 5 s"):
        kp.check_gait_period(30.0)


def test_mapping_guess_from_the_files_own_names(tmp_path):
    parts = ["poll", "croup", "RF_hoof_tip", "LF_hoof_tip", "RH_hoof_tip", "LH_hoof_tip"]
    path, _ = write_walker(tmp_path / "c.csv", parts, extra=["withers", "LF_fetlock", "RH_hock"])
    with pytest.raises(KeypointsError) as e:
        load_keypoints(path)
    msg = str(e.value)
    assert "mapping.head=poll mapping.rump=croup mapping.FR=RF_hoof_tip mapping.FL=LF_hoof_tip " \
           "mapping.RR=RH_hoof_tip mapping.RL=LH_hoof_tip" in msg
    assert "--mapping head=poll,rump=croup,FR=RF_hoof_tip,FL=LF_hoof_tip,RR=RH_hoof_tip,RL=LH_hoof_tip" in msg
    # Horse-10-like and SuperAnimal-like spellings; a role with no candidate is left as '?'.
    from vian_jax.motion.keypoints import guess_mapping

    assert guess_mapping(["Nose", "Offfrontfoot", "Nearfrontfoot", "Offhindfoot", "Nearhindfoot", "Ischium"]) == {
        "head": "Nose", "rump": "Ischium", "FR": "Offfrontfoot", "FL": "Nearfrontfoot", "RR": "Offhindfoot",
        "RL": "Nearhindfoot"}
    assert guess_mapping(["head", "tail_base", "front_right_paw", "front_left_paw", "back_right_paw",
                          "back_left_paw", "back_middle"]) == {
        "head": "head", "rump": "tail_base", "FR": "front_right_paw", "FL": "front_left_paw",
        "RR": "back_right_paw", "RL": "back_left_paw"}
    assert guess_mapping(["snout", "near_fore_hoof", "tail_end"]) == {"head": "snout", "FL": "near_fore_hoof"}


def test_other_tools_files_through_movement(tmp_path):
    """SLEAP (.slp, written by sleap-io) and DeepLabCut through the optional movement reader."""
    pytest.importorskip("movement", reason='the optional reader: pip install "vian_jax[formats]"')
    sio = pytest.importorskip("sleap_io", reason="installed with movement")
    xy = walker()
    skeleton = sio.Skeleton(list(VIAN_PARTS))  # (sleap-io turns the list it is given into Nodes)
    video = sio.Video(filename=str(tmp_path / "walk.mp4"), open_backend=False)
    frames = [
        sio.LabeledFrame(video=video, frame_idx=t, instances=[sio.PredictedInstance.from_numpy(
            points_data=xy[t], skeleton=skeleton, point_scores=np.full(6, 0.9), score=0.9)])
        for t in range(40) if t != 5  # frame 5 not tracked
    ]
    sio.save_slp(sio.Labels(labeled_frames=frames, videos=[video], skeletons=[skeleton]), str(tmp_path / "walk.slp"))
    kp = load_keypoints(tmp_path / "walk.slp", fps=30, image_height=480)
    assert kp.n_frames == 40 and kp.mapping_name == "vian" and kp.interpolated[5].all()
    np.testing.assert_allclose(kp.xy[6, :, 0], xy[6, :, 0], atol=1e-3)
    path, _ = write_walker(tmp_path / "c.csv")
    np.testing.assert_allclose(load_keypoints(path, source_software="DeepLabCut").xy, load_keypoints(path).xy)
    with pytest.raises(KeypointsError, match=r"source_software='Zebra': expected one of \['DeepLabCut', 'SLEAP'"):
        load_keypoints(path, source_software="Zebra")
