"""Built-in example clips: shipped files, generator, ground truth (vian_jax.examples)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from vian_jax.examples import example_path, example_truth, load_example, NAMES
from vian_jax.examples.generate import GAITS, main, simulate
from vian_jax.motion.keypoints import body_frame, FEET, load_keypoints

GAIT_NAMES = [n for n in NAMES if n in GAITS]


def _touchdowns(on: np.ndarray) -> np.ndarray:
    """Frames where a foot goes from swing to stance."""
    return np.flatnonzero(on[1:] & ~on[:-1]) + 1


def _autocorr_period(x: np.ndarray, lo: int, hi: int) -> float:
    """Lag (frames, parabolic refinement) of the autocorrelation peak of x within [lo, hi]."""
    x = x - x.mean()
    ac = np.correlate(x, x, "full")[len(x) - 1 :]
    k = lo + int(np.argmax(ac[lo : hi + 1]))
    a, b, c = ac[k - 1], ac[k], ac[k + 1]
    return k + 0.5 * (a - c) / (a - 2 * b + c)


def test_shipped_files_look_like_deeplabcut():
    for name in NAMES:
        path = example_path(name)
        assert path.stat().st_size < 300_000
        with path.open() as f:
            rows = list(csv.reader(f))
        assert rows[0][0] == "scorer" and rows[0][1].startswith("DLC_resnet50_")
        assert rows[1][0] == "bodyparts" and rows[1][1:4] == ["head"] * 3
        assert rows[2][:4] == ["coords", "x", "y", "likelihood"]
        assert [r[0] for r in rows[3:6]] == ["0", "1", "2"]
        side = json.loads(path.with_suffix(".json").read_text())
        assert side["fps"] > 0 and len(side["image_size"]) == 2 and side["truth"]["n_frames"] == len(rows) - 3
        assert 3.0 <= side["truth"]["duration_s"] <= 8.0
    with pytest.raises(KeyError, match="unknown example"):
        example_path("cat_jump")


def test_generator_reproduces_shipped_files(tmp_path):
    main(["--out", str(tmp_path)])
    for name in NAMES:
        shipped, fresh = example_path(name), tmp_path / f"{name}.csv"
        assert json.loads(fresh.with_suffix(".json").read_text()) == json.loads(shipped.with_suffix(".json").read_text())
        a, b = shipped.read_text().splitlines(), fresh.read_text().splitlines()
        assert a[:3] == b[:3] and len(a) == len(b)
        same = sum(x == y for x, y in zip(a, b)) / len(a)
        # Byte-identical on this machine; allow a last-digit difference from another libm.
        va = np.array([[float(c) if c else np.nan for c in r.split(",")] for r in a[3:]])
        vb = np.array([[float(c) if c else np.nan for c in r.split(",")] for r in b[3:]])
        np.testing.assert_allclose(va, vb, atol=1.1e-3, rtol=0)
        assert same > 0.99, f"{name}: only {same:.1%} of lines identical"


@pytest.mark.parametrize("name", NAMES)
def test_example_loads_complete(name):
    kp = load_example(name)
    truth = example_truth(name)
    assert kp.fps == truth["fps"] and kp.n_frames == truth["n_frames"]
    assert kp.mapping_name == "vian" and kp.image_size is not None
    assert kp.gaps == () and np.isfinite(kp.xy).all()
    # The tracking errors are in the file, and cleaning handled them.
    assert (kp.likelihood < kp.likelihood_cutoff).sum() >= 10
    assert kp.interpolated.sum() >= 10
    undone = sorted((s.roles, s.start, s.stop) for s in kp.swaps)
    made = sorted((tuple(s["roles"]), s["start"], s["stop"]) for s in truth["tracking"]["swaps"])
    assert undone == made
    if name in GAITS:
        assert len(made) >= 2
    bt = body_frame(kp)
    assert bt.facing == (1 if truth["facing"] == "right" else -1)
    assert bt.body_length == pytest.approx(truth["body_length_m"] * truth["pixels_per_metre"], rel=0.05)


@pytest.mark.parametrize("name", GAIT_NAMES)
def test_gait_truth_matches_clean_kinematics(name):
    clip, truth = simulate(name), example_truth(name)
    assert clip.truth["period_s"] == truth["period_s"]
    fps, period = truth["fps"], truth["period_frames"]
    z = clip.world[:, 2:, 2]
    on = z <= 1e-12
    np.testing.assert_array_equal(on, clip.contact)
    td = {f: _touchdowns(on[:, i]) for i, f in enumerate(FEET)}
    for i, f in enumerate(FEET):
        # Period: mean interval between touchdowns, within a frame's rounding.
        assert np.diff(td[f]).mean() == pytest.approx(period, abs=0.5)
        # Duty factor over whole cycles from the first touchdown.
        a = td[f][0]
        b = a + int(round(int((len(z) - a) / period) * period))
        assert on[a:b, i].mean() == pytest.approx(truth["duty_factor"][f], abs=1.0 / period)
        # Phase offset: first touchdown after FR's, in cycles.
        later = td[f][td[f] >= td["FR"][0]][0]
        off = ((later - td["FR"][0]) / period) % 1.0
        expect = truth["phase_offsets"][f]
        assert min(abs(off - expect), 1 - abs(off - expect)) <= 1.0 / period
        # Stride length: successive footholds of one foot are one stride apart.
        holds = clip.world[td[f], 2 + i, 0]
        np.testing.assert_allclose(np.diff(holds), truth["stride_length_m"], atol=1e-9)
        # Swing height.
        assert z[:, i].max() == pytest.approx(truth["swing_height_m"][f], rel=0.02)
    assert truth["speed_m_s"] == pytest.approx(truth["stride_length_m"] / truth["period_s"], rel=1e-5)
    order = sorted(FEET, key=lambda f: ((td[f][td[f] >= td["FR"][0]][0] - td["FR"][0]) / period) % 1.0)
    assert order == truth["footfall_order"]
    mid = np.median(clip.world[:, :2, 0], axis=0)
    assert mid[0] - mid[1] == pytest.approx(truth["body_length_m"], abs=0.02)
    assert np.isclose(truth["period_s"] * fps, period)


def test_gait_parameters_are_the_published_ones():
    walk, trot = example_truth("horse_walk"), example_truth("dog_trot")
    # Lateral-sequence walk: LH, LF, RH, RF (= RL, FL, RR, FR) a quarter cycle apart.
    off = walk["phase_offsets"]
    assert [off[f] for f in ("RL", "FL", "RR", "FR")] == [0.25, 0.5, 0.75, 0.0]
    assert walk["footfall_order"] == ["FR", "RL", "FL", "RR"]
    assert all(0.6 <= d <= 0.65 for d in walk["duty_factor"].values())
    assert 0.9 <= walk["stride_frequency_hz"] <= 1.0 and 1.5 <= walk["stride_length_m"] <= 1.8
    # Trot: diagonal pairs in phase, half a cycle apart.
    off = trot["phase_offsets"]
    assert off["FR"] == off["RL"] == 0.0 and off["FL"] == off["RR"] == 0.5
    assert all(0.4 <= d <= 0.5 for d in trot["duty_factor"].values())
    assert 2.0 <= trot["stride_frequency_hz"] <= 3.0 and 0.8 <= trot["stride_length_m"] <= 1.2
    for name in NAMES:
        assert example_truth(name)["sources"]


@pytest.mark.parametrize("name", GAIT_NAMES)
def test_gait_clip_measured_from_keypoints(name):
    """What a user's pipeline sees in the noisy 2D clip agrees with the ground truth."""
    truth = example_truth(name)
    bt = body_frame(load_example(name))
    clip = simulate(name)
    rel = clip.world[:, 2:, 0] - 0.5 * (clip.world[:, 0, 0] + clip.world[:, 1, 0])[:, None]
    period = truth["period_frames"]
    ppm = truth["pixels_per_metre"]
    lo, hi = int(0.7 * period), int(1.3 * period)
    for i, f in enumerate(FEET):
        for axis in (0, 1):
            assert _autocorr_period(bt.feet[:, i, axis], lo, hi) == pytest.approx(period, rel=0.05)
        # The fore-aft sweep of a foot relative to the body, in metres, as in the 3D kinematics
        # (a little more than duty factor x stride length: the foot keeps still for a moment after
        # lift-off while the body goes on).
        x = bt.feet[:, i, 0]
        sweep = (np.percentile(x, 98) - np.percentile(x, 2)) / ppm
        sweep3d = np.percentile(rel[:, i], 98) - np.percentile(rel[:, i], 2)
        assert sweep == pytest.approx(sweep3d, rel=0.1)
        assert truth["duty_factor"][f] * truth["stride_length_m"] < sweep3d < 1.5 * truth["duty_factor"][f] * truth["stride_length_m"]
        assert (bt.feet[:, i, 1] < -0.5 * truth["body_length_m"] * ppm).all()  # well below the body
    assert np.abs(bt.beta).max() < 0.2
    # The animal crosses the frame: a trend in image x of hundreds of pixels.
    kp = load_example(name)
    drift = kp.xy[-1, :2, 0].mean() - kp.xy[0, :2, 0].mean()
    assert abs(drift) > 300 and np.sign(drift) == (1 if truth["facing"] == "right" else -1)


def test_backflip_truth_and_clip():
    clip, truth = simulate("backflip"), example_truth("backflip")
    fps, ev = truth["fps"], truth["events_s"]
    t = np.arange(truth["n_frames"]) / fps
    z = clip.world[:, 2:, 2]
    np.testing.assert_array_equal(z <= 1e-12, clip.contact)
    air = (t > ev["takeoff"] + 1e-9) & (t < ev["hind_touchdown"] - 1e-9)
    assert (~clip.contact[air]).all()  # ballistic flight: no foot on the ground
    assert clip.contact[t < ev["crouch_start"]].all() and clip.contact[t >= ev["stand"]].all()
    fore_off = (t > ev["front_liftoff"] + 1e-9) & (t < ev["takeoff"])
    assert (~clip.contact[fore_off, :2]).all() and clip.contact[fore_off, 2:].all()
    origin_z = 0.5 * (clip.world[:, 0, 2] + clip.world[:, 1, 2])
    assert origin_z.max() == pytest.approx(truth["peak_origin_height_m"], abs=0.01)
    assert clip.beta[-1] - clip.beta[0] == pytest.approx(truth["rotation_rad"], abs=1e-6)
    assert truth["rotation_rad"] == pytest.approx(2 * math.pi)
    # Seen in the 2D keypoints: one full backward turn, mostly during the flight.
    bt = body_frame(load_example("backflip"))
    assert bt.beta[-10:].mean() - bt.beta[:10].mean() == pytest.approx(2 * math.pi, abs=0.15)
    i0, i1 = int(ev["takeoff"] * fps), int(ev["hind_touchdown"] * fps)
    assert bt.beta[i1] - bt.beta[i0] > 0.7 * 2 * math.pi
    assert np.all(np.diff(bt.beta[i0:i1]) > 0)


@pytest.mark.parametrize("name", NAMES)
def test_tracking_noise_level(name):
    clip = simulate(name)
    rep = clip.truth["tracking"]
    bad = np.zeros(clip.likelihood.shape, bool)
    for e in rep["occlusions"] + rep["crossing_occlusions"]:
        bad[e["start"] : e["stop"], list(("head", "rump") + FEET).index(e["role"])] = True
    for e in rep["swaps"]:
        for r in e["roles"]:
            bad[e["start"] : e["stop"], list(("head", "rump") + FEET).index(r)] = True
    err = (clip.xy_px - clip.clean_px)[~bad]
    assert err.std() == pytest.approx(rep["noise_px"], rel=0.15)
    assert (clip.likelihood[~bad] > 0.85).all() and (clip.likelihood[bad] < 0.98).all()


def test_simulate_is_deterministic():
    a, b = simulate("dog_trot"), simulate("dog_trot")
    np.testing.assert_array_equal(a.xy_px, b.xy_px)
    np.testing.assert_array_equal(a.likelihood, b.likelihood)


def test_load_example_passes_options():
    kp = load_example("horse_walk", likelihood_cutoff=0.0, fix_swaps=False)
    assert kp.swaps == () and kp.interpolated.sum() == 0
    assert load_keypoints(example_path("horse_walk")).mapping_name == "vian"
