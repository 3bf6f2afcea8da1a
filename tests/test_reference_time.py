"""Time-indexed references (reference.index=time): the clip's own cycles one after another, looped.

Hand values for unfold_cycles / time_reference / gait_phase; the raw series reproduced at the frame
times; a generated walk with one higher stride, played in time but averaged away by the fold (and by
X-11); save/load; the config field and the variants; the env and the smoke training with each indexing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vian_jax import config as config_lib
from vian_jax.learn import runs
from vian_jax.motion import reference as R
from vian_jax.motion.keypoints import BodyTrack

#: The generated walk: 8 cycles of P frames at FPS, foot-cycle ODD (every foot) lifted ODD_LIFT times higher.
P, FPS, CYCLES, ODD, ODD_LIFT, DUTY = 30, 30.0, 8, 4, 1.8, 0.7
OFFSETS = (0.0, 0.5, 0.75, 0.25)  # FR, FL, RR, RL: a lateral-sequence walk


def walk_track(odd_lift: float = ODD_LIFT, seed: int = 0) -> BodyTrack:
    """A side-view walk in the level frame (beta 0, origin 0): stance moves the foot back at constant
    speed, swing forward on a smoothstep and up on sin^2; foot-cycle ODD is ``odd_lift`` times higher.
    Swing peaks (height) at phase DUTY + (1 - DUTY) / 2 = 0.85 of each foot's cycle."""
    T = CYCLES * P + 1
    t = np.arange(T, dtype=np.float64)
    feet = np.zeros((T, 4, 2))
    for i, off in enumerate(OFFSETS):
        s = t / P - off
        k = np.floor(s)
        u = s - k
        w = np.clip((u - DUTY) / (1.0 - DUTY), 0.0, 1.0)
        x = np.where(u < DUTY, 0.5 - u / DUTY, -0.5 + 3 * w**2 - 2 * w**3)
        z = np.where(u < DUTY, 0.0, np.sin(np.pi * w) ** 2) * np.where(k == ODD, odd_lift, 1.0)
        feet[:, i, 0] = 40.0 * x + (60.0 if i < 2 else -60.0)
        feet[:, i, 1] = -80.0 + 15.0 * z
    feet += 0.2 * np.random.default_rng(seed).normal(size=feet.shape)
    return BodyTrack(beta=np.zeros(T), feet=feet, body_length=120.0, fps=FPS, t=t / FPS,
                     origin=np.zeros((T, 2)), facing=1, source="odd_walk")


@pytest.fixture(scope="module")
def raw_walk():
    ref, details = R.build_reference(walk_track(), use_x11=False, return_details=True)
    return ref, details, R.time_reference(ref, details)


@pytest.fixture(scope="module")
def x11_walk():
    ref, details = R.build_reference(walk_track(), use_x11=True, return_details=True)
    return ref, details, R.time_reference(ref, details)


# --------------------------------------------------------------------------------------------- #
# Hand values


def test_unfold_cycles_hand_values():
    # y = t^2: the cubic spline through the frames is exact; samples at t0 + (k + j / n) p.
    y = np.arange(13, dtype=np.float64) ** 2
    got = R.unfold_cycles(y, 4.0, 2, t0=1.0, cycles=2)
    np.testing.assert_allclose(got, [1.0, 9.0, 25.0, 49.0])
    assert R.whole_cycles(13, 4.0, 1.0) == 2 and R.whole_cycles(13, 4.0, 0.0) == 3
    with pytest.raises(ValueError, match="do not fit in 13 frames"):
        R.unfold_cycles(y, 4.0, 2, t0=1.0, cycles=3)
    # Its mean over the cycles is the fold (phases whose occurrences all lie in the K cycles).
    p, n, K = 23.5, 10, 6
    tt = np.arange(int(K * p) + 1, dtype=np.float64)
    yy = np.sin(2 * np.pi * tt / p) + 0.3 * np.sin(6 * np.pi * tt / p + 1.0) + 0.01 * tt
    mean, _, count = R.fold_cycles(yy, p, n)
    unf = R.unfold_cycles(yy, p, n, t0=0.0, cycles=K).reshape(K, n)
    assert (count[1:] == K).all()
    np.testing.assert_allclose(unf.mean(axis=0)[1:], mean[1:], atol=1e-12)


def _hand_reference():
    """A one-cycle reference of n = 4 and its details on 13 frames: period 4 frames at 10 fps, phase
    0 at frame 1, scaled x(t) = t and z(t) = t^2 / 100 for every foot, beta(t) = t / 10."""
    T, n = 13, 4
    t = np.arange(T, dtype=np.float64)
    scaled = np.stack([np.broadcast_to(t[:, None], (T, 4)), np.broadcast_to(t[:, None] ** 2 / 100, (T, 4))], axis=-1)
    meta = {"period_frames": "4", "phase0_frame": "1", "fps": "10", "gamma": "0.1", "source": "hand", "variant": "raw"}
    ref = R.Reference(foot=np.zeros((n, 4, 2)), contact=np.zeros((n, 4)), foot_vel=np.zeros((n, 4, 2)),
                      beta=np.zeros(n), period=np.float32(0.4), keyframes=np.zeros(0, np.int32), periodic=True,
                      meta=tuple(sorted(meta.items())))
    details = R.ReferenceDetails(t=t / 10, raw=scaled, pattern=scaled, scaled=scaled, contact=np.zeros((T, 4)),
                                 threshold=np.zeros(4), beta=t / 10, periodic=True, phase=np.mod((t - 1) / 4, 1.0))
    return ref, details


def test_time_reference_hand_values():
    ref, details = _hand_reference()
    tr = R.time_reference(ref, details)
    # K = floor((13 - 1 - 1) / 4) = 2 cycles of 4 samples at frames 1, 2, ..., 8.
    assert tr.cycles == 2 and tr.n == 8 and tr.periodic
    assert float(tr.period) == pytest.approx(0.8)  # 2 cycles x 4 frames / 10 fps
    x = np.arange(1.0, 9.0)
    np.testing.assert_allclose(np.asarray(tr.foot)[:, 0, 0], x - 4.5, atol=1e-6)  # zero mean
    z = x**2 / 100 - 0.01  # minimum 0
    np.testing.assert_allclose(np.asarray(tr.foot)[:, 2, 1], z, atol=1e-6)
    # Contact: line 0 + 0.1 x 0.63 = 0.063 -> frames 1 and 2 (z = 0, 0.03) on the ground.
    np.testing.assert_array_equal(np.asarray(tr.contact)[:, 1], [1, 1, 0, 0, 0, 0, 0, 0])
    # Velocity: central differences, dt = 0.1 s, wrapping from frame 8 back to frame 1.
    vx = np.asarray(tr.foot_vel)[:, 3, 0]
    np.testing.assert_allclose(vx, [-30.0, 10, 10, 10, 10, 10, 10, -30.0], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(tr.beta), (x - 4.5) / 10, atol=1e-6)
    meta = dict(tr.meta)
    assert meta["index"] == "time" and meta["cycles"] == "2" and meta["time_frames"] == "1..9"
    # Sampling at a clip time between grid samples: frame 3.5 is phase (3.5 - 1) / 8.
    s = R.sample(tr, (3.5 - 1.0) / 8.0)
    np.testing.assert_allclose(np.asarray(s["foot"])[0], [3.5 - 4.5, (3.0**2 + 4.0**2) / 2 / 100 - 0.01], atol=1e-6)
    # Errors: only a one-cycle gait reference with its details.
    with pytest.raises(ValueError, match="one-cycle gait reference"):
        R.time_reference(tr, details)


def test_gait_phase_hand_values():
    one = R.sine_reference()
    np.testing.assert_allclose(R.gait_phase(one, jnp.array([0.0, 0.25, 0.999])), [0.0, 0.25, 0.999], atol=1e-6)
    ref, details = _hand_reference()
    two = R.time_reference(ref, details)
    np.testing.assert_allclose(R.gait_phase(two, jnp.array([0.0, 0.25, 0.5, 0.75])), [0.0, 0.5, 0.0, 0.5], atol=1e-6)


# --------------------------------------------------------------------------------------------- #
# The generated walk


def test_sampling_by_time_reproduces_the_raw_series_at_the_frame_times(raw_walk):
    ref, details, tr = raw_walk
    meta = dict(tr.meta)
    t0, p, K = float(meta["phase0_frame"]), float(meta["period_frames"]), tr.cycles
    assert K == R.whole_cycles(CYCLES * P + 1, p, t0) >= CYCLES - 1
    frames = np.arange(int(np.ceil(t0)), int(np.floor(t0 + K * p)))
    got = np.asarray(jax.vmap(lambda ph: R.sample(tr, ph)["foot"])(jnp.asarray((frames - t0) / (K * p))))
    # variant rl's pattern: raw minus its mean, scaled by X_lim / range over the clip (no X-11, no fold)
    raw = details.raw
    a = np.array([R.DEFAULT_STRIDE_RANGE, R.DEFAULT_LIFT_RANGE]) / np.ptp(raw, axis=0)
    want = a * raw[frames]
    # up to each foot's constant (x mean, stance height): differences from the first covered frame
    err = (got - got[:1]) - (want - want[:1])
    # linear between 100 samples per cycle (0.3 frames apart) on the spline through the frames [m]: below
    # 1 mm (0.5 % of X_lim) where the spline bends most (a swing's start), 0.2 mm rms
    assert np.abs(err).max() < 1e-3 and np.sqrt(np.mean(err**2)) < 2e-4, (np.abs(err).max(), np.sqrt(np.mean(err**2)))
    # and the series differs from one cycle to the next: FR's odd stride (frames 120-150) against the one before
    assert np.abs(want[(frames >= 120) & (frames < 150), 0, 1] - want[(frames >= 90) & (frames < 120), 0, 1]).max() > 0.02


def test_an_odd_cycle_is_played_in_time_and_averaged_away_by_the_fold(raw_walk):
    ref, _, tr = raw_walk
    meta = dict(tr.meta)
    t0, p, K, n = float(meta["phase0_frame"]), float(meta["period_frames"]), tr.cycles, ref.n
    z = np.asarray(tr.foot)[..., 1]
    per_cycle = z.reshape(K, n, 4).max(axis=1)  # (K, 4) highest point of each cycle
    normal = np.median(per_cycle, axis=0)
    odd = per_cycle > 1.5 * normal
    assert (odd.sum(axis=0) == 1).all(), per_cycle  # exactly one high cycle per foot
    # the high sample lies at the odd swing's peak: frame (ODD + offset + 0.85) P of the generator
    peak_frame = t0 + np.argmax(z, axis=0) / n * p
    np.testing.assert_allclose(peak_frame, [(ODD + off + 0.85) * P for off in OFFSETS], atol=1.0)
    # ... and the odd stride sets the scale: 1.8 x the other strides' lift at X_lim = 0.07 m
    np.testing.assert_allclose(z.max(axis=0), R.DEFAULT_LIFT_RANGE, rtol=0.05)
    np.testing.assert_allclose(normal, R.DEFAULT_LIFT_RANGE / ODD_LIFT, rtol=0.08)
    # The folded cycle averages it into every cycle: no sample near the odd one's height.
    folded = np.asarray(ref.foot)[..., 1].max(axis=0)
    assert (folded < 1.15 * normal).all() and (folded < 0.7 * z.max(axis=0)).all(), (folded, normal)
    # The contact reference comes from the same cycles: the odd swing is off the ground at its peak.
    c = np.asarray(tr.contact)
    assert not c[np.argmax(z, axis=0), np.arange(4)].any()
    assert 0.55 < c.mean() < 0.85


def test_x11_seasonal_in_time_is_nearly_the_folded_cycle(x11_walk):
    """X-11's seasonal is periodic: the odd stride goes to the irregular part, and time- and
    cycle-indexing nearly coincide (docs/reference.md has the numbers on the built-in clips)."""
    ref, _, tr = x11_walk
    K, n = tr.cycles, ref.n
    per_cycle = np.asarray(tr.foot)[..., 1].reshape(K, n, 4).max(axis=1)
    assert (per_cycle.max(axis=0) < 1.1 * per_cycle.min(axis=0)).all(), per_cycle
    diff = np.asarray(tr.foot).reshape(K, n, 4, 2) - np.asarray(ref.foot)[None]
    assert np.sqrt(np.mean(diff**2)) < 0.003  # [m]; the raw reference's odd cycle alone is ~0.03 m off


def test_save_load_keeps_cycles_and_reads_older_files(tmp_path, raw_walk):
    _, _, tr = raw_walk
    back = R.load_reference(R.save_reference(tr, tmp_path / "time.npz"))
    assert back.cycles == tr.cycles and back.n == tr.n
    np.testing.assert_array_equal(np.asarray(back.foot), np.asarray(tr.foot))
    data = dict(np.load(tmp_path / "time.npz"))
    old = {k: v for k, v in data.items() if k != "cycles"}  # written before the field existed
    np.savez(tmp_path / "old.npz", **old)
    assert R.load_reference(tmp_path / "old.npz").cycles == 1
    np.savez(tmp_path / "bad.npz", **{**old, "cycles": np.asarray(3)})  # 700 samples are not 3 cycles
    with pytest.raises(R.ReferenceFileError, match=r"bad.npz: field 'cycles'.*dividing n = 700"):
        R.load_reference(tmp_path / "bad.npz")


# --------------------------------------------------------------------------------------------- #
# Configuration


def test_reference_index_follows_the_variant_unless_given():
    index = lambda *o: config_lib.compose(list(o)).reference.index  # noqa: E731
    assert index() == "cycle" and index("variant=x11") == "cycle" and index("variant=rl_folded") == "cycle"
    assert index("variant=rl") == "time"
    assert index("variant=vian", "reference.index=time") == "time"
    assert index("variant=rl", "reference.index=cycle") == "cycle"
    assert index("task=backflip", "variant=rl") == "cycle"
    cfg = config_lib.compose(["variant=rl"])
    assert not config_lib.uses_x11(cfg) and config_lib.uses_x11(config_lib.compose(["variant=x11"]))
    assert "reference:\n  index: time" in config_lib.to_yaml(cfg)
    # TrainConfig built in Python: None until resolved, the same resolution
    assert config_lib.reference_index(config_lib.TrainConfig(variant="rl")) == "time"
    for bad, msg in ((["reference.index=frame"], "expected one of"),
                     (["variant=rl_folded", "reference.index=time"], "is variant=rl")):
        with pytest.raises(ValueError, match=msg):
            config_lib.compose(bad)
    with pytest.raises(ValueError, match="plays its reference by cycle only"):  # the task's own rule, where the run is prepared
        runs.prepare(config_lib.compose(["task=backflip", "reference.index=time"]))


def test_a_run_folder_without_the_reference_field_is_refused(tmp_path):
    text = config_lib.to_yaml(config_lib.compose(["variant=rl", "env.sim_dt=0.005", "env.scene=flat"]))
    old = "\n".join(line for line in text.splitlines() if not line.startswith(("reference:", "  index:", "  contact:")))
    assert "index" not in old
    (tmp_path / "config.yaml").write_text(old)
    with pytest.raises(ValueError, match=r"config.yaml: no field 'reference': a run folder written by an older version"):
        config_lib.from_yaml(tmp_path / "config.yaml")
    (tmp_path / "config.yaml").write_text(text)
    assert config_lib.from_yaml(tmp_path / "config.yaml").reference.index == "time"


# --------------------------------------------------------------------------------------------- #
# The env and training with each indexing (MJX compiles: slow)


@pytest.mark.slow
@pytest.mark.parametrize("index", ["cycle", "time"])
def test_env_runs_with_each_indexing(raw_walk, index):
    from vian_jax import tasks

    ref, _, tr = raw_walk
    reference = tr if index == "time" else ref
    env = tasks.make("gait", reference=reference, randomization={"enabled": False})
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    state = reset(jax.random.split(jax.random.PRNGKey(0), 2))
    actions = jax.random.uniform(jax.random.PRNGKey(1), (4, 2, env.action_size), minval=-1, maxval=1)
    actions = actions.at[:, :, 20].set(0.0)  # Delta T = 0: the phase advances by ctrl_dt / period
    for a in actions:
        state = step(state, a)
        for key, shape in env.observation_size.items():
            assert state.obs[key].shape == (2, *shape)
        assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves((state.obs, state.reward, state.metrics)))
    # 4 steps of 0.02 s over the grid's duration: one cycle, or the clip's K cycles
    np.testing.assert_allclose(state.info["phase"], 4 * env.dt / float(reference.period), rtol=1e-4)
    # the policy sees the gait phase (sin, cos) either way: obs[.., 12 h + 20 : 12 h + 22]
    h = env.config.history
    gait = float(R.gait_phase(reference, state.info["phase"][0]))
    np.testing.assert_allclose(state.obs["state"][0, 12 * h + 20: 12 * h + 22],
                               [np.sin(2 * np.pi * gait), np.cos(2 * np.pi * gait)], atol=1e-5)


@pytest.mark.slow
def test_smoke_preset_trains_on_the_time_indexed_raw_reference(tmp_path):
    """variant=rl (time-indexed); the cycle-indexed smoke run is tests/test_train.py's fixture."""
    run_dir = tmp_path / "rl_time"
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    args = ["gait=dog", "variant=rl", "preset=smoke", "ppo.num_epochs=1", "eval.num_trials=2", "video=false",
            f"run_dir={run_dir}"]
    proc = subprocess.run([sys.executable, "-m", "vian_jax.train", *args], capture_output=True, text=True,
                          timeout=900, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    cfg = config_lib.from_yaml(run_dir / "config.yaml")
    assert cfg.variant == "rl" and cfg.reference.index == "time"
    ref = R.load_reference(run_dir / "reference.npz")
    assert ref.cycles > 1 and ref.n == ref.cycles * R.DEFAULT_GRID and dict(ref.meta)["index"] == "time"
    results = json.loads((run_dir / "eval.json").read_text())
    for k in ("success_rate", "mean_speed", "mean_stamp_consistency", "mean_movement_consistency"):
        assert np.isfinite(results[k]), (k, results[k])


@pytest.mark.parametrize("contact", ["speed", "height"])
def test_gait_summary_and_describe_of_a_time_indexed_reference(contact):
    """gait_summary / describe of K cycles in time: the period of one cycle (not K), duty factors and
    touch-down phases as the one-cycle reference gives them, no warning on a clean walk. Old code:
    the period of the K cycles, the height rule's one swing over the whole grid (one touch-down for
    the K cycles), and no contradiction check."""
    ref, details = R.build_reference(walk_track(), use_x11=False, contact=contact, return_details=True)
    tref = R.time_reference(ref, details)
    assert tref.cycles > 1
    g1, gk = R.gait_summary(ref), R.gait_summary(tref)
    assert gk.period == pytest.approx(g1.period, rel=1e-5) == pytest.approx(P / FPS, rel=0.01)
    np.testing.assert_allclose(gk.duty, g1.duty, atol=0.03)
    assert _circ_max(gk.offsets, np.array(OFFSETS)) < 0.03, gk.offsets
    assert gk.order == g1.order == ("FR", "RL", "FL", "RR")
    assert gk.warnings == ()
    text = R.describe(tref)
    assert f"period {P / FPS:.3f} s" in text and "footfall order FR -> RL -> FL -> RR" in text
    assert f"{tref.cycles} cycles in time" in text


def _circ_max(a, b) -> float:
    d = np.mod(np.asarray(a) - np.asarray(b), 1.0)
    return float(np.minimum(d, 1.0 - d).max())
