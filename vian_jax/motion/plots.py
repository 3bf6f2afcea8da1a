"""Figures of the motion adaptor (paper Figs. 3, 4 and 5, the folded cycle and the key frames).

:func:`reference_figures` writes every figure that applies to a reference into a folder and returns
their paths. Each figure has its own function taking the reference and its
:class:`vian_jax.motion.reference.ReferenceDetails` and returning a matplotlib ``Figure`` (drawn with the
Agg canvas, no pyplot state), so a notebook can show one directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from vian_jax.motion.reference import FOOT_NAMES, Reference, ReferenceDetails

AXIS_NAMES = ("forward x", "height z")
#: Paper Fig. 5 colours: low speed light green, moving forward dark green, backward white.
MOTION_COLOURS = {"low speed": "#b8e6b0", "forward": "#2e7d32", "backward": "#ffffff"}


def _figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _meta(ref: Reference) -> dict:
    return dict(ref.meta)


def inferred_feet(ref: Reference) -> set[str]:
    """Feet of a near-side-only clip built from their partner (not seen), from the reference's mapping."""
    return {f for f in FOOT_NAMES if f"{f}=inferred" in _meta(ref).get("mapping", "")}


def _foot_labels(ref: Reference) -> list[str]:
    """FOOT_NAMES, an inferred foot marked "FR (inferred)"."""
    built = inferred_feet(ref)
    return [f"{f} (inferred)" if f in built else f for f in FOOT_NAMES]


def _title(ref: Reference, what: str) -> str:
    m = _meta(ref)
    from vian_jax.config import clip_label

    src = clip_label(m.get("source", "?"), 48)
    return f"{what} — {src} ({m.get('variant', '?')})"


def decomposition_figure(ref: Reference, details: ReferenceDetails, axis: int) -> Figure:
    """Paper Fig. 3: one axis of every foot split by X-11 into trend, seasonal and irregular [px]."""
    if details.seasonal is None:
        raise ValueError("decomposition_figure: the reference was built without X-11 (use_x11=False)")
    t = details.t
    fig = _figure(14, 7.5)
    axes = fig.subplots(3, 4, sharex=True, sharey="row")
    for i, foot in enumerate(FOOT_NAMES):
        a0, a1, a2 = axes[0, i], axes[1, i], axes[2, i]
        obs = details.raw[:, i, axis]
        a0.plot(t, obs, color="0.55", lw=1.0, label="observed y")
        a0.plot(t, details.trend[:, i, axis], color="C3", lw=1.8, label="trend TC")
        a1.plot(t, details.seasonal[:, i, axis], color="C0", lw=1.3)
        a2.plot(t, details.irregular[:, i, axis], color="C2", lw=0.9)
        a0.set_title(foot)
        a2.set_xlabel("time [s]")
        for a in (a0, a1, a2):
            a.grid(alpha=0.3)
    axes[0, 0].set_ylabel("observed, trend [px]")
    axes[1, 0].set_ylabel("seasonal S [px]")
    axes[2, 0].set_ylabel("irregular I [px]")
    axes[0, 0].legend(loc="best", fontsize=8)
    m = _meta(ref)
    fig.suptitle(
        _title(ref, f"X-11 decomposition y = TC + S + I of foot {AXIS_NAMES[axis]}")
        + f"\nperiod {float(m.get('period_frames', 'nan')):.2f} frames, resampled to P = {m.get('x11_P', '?')}, "
        f"seasonal {m.get('x11_seasonal_ma', '?')}, trend Henderson {m.get('x11_trend_ma', '?')}"
    )
    return fig


def _shade(ax, t: np.ndarray, mask: np.ndarray, colour: str, alpha: float = 1.0) -> None:
    """Shades the runs of frames where ``mask`` is True (each sample covers half a step either side)."""
    if t.size < 2:
        return
    half = 0.5 * (t[1] - t[0])
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    starts = np.nonzero(m[1:] & ~m[:-1])[0]
    stops = np.nonzero(~m[1:] & m[:-1])[0]
    for a, b in zip(starts, stops):
        ax.axvspan(t[a] - half, t[b - 1] + half, color=colour, alpha=alpha, lw=0, zorder=0)


def contact_figure(ref: Reference, details: ReferenceDetails) -> Figure:
    """Paper Fig. 4: foot height over the clip with the threshold line h_min + gamma (h_max - h_min);
    frames with d_i = 1 (foot on the ground) shaded."""
    m = _meta(ref)
    gamma = float(m.get("gamma", "nan"))
    t = details.t
    fig = _figure(12, 8)
    axes = fig.subplots(4, 1, sharex=True)
    for i, foot in enumerate(FOOT_NAMES):
        ax = axes[i]
        if details.periodic:
            h = details.scaled[:, i, 1]
            line = details.threshold[i]
            unit = "m"
        else:
            h = details.world_height[:, i]
            line = h.min() + gamma * (h.max() - h.min())
            unit = "px, image"
        _shade(ax, t, details.contact[:, i] > 0.5, "#ffd9a8")
        ax.plot(t, h, color="C0", lw=1.4)
        ax.axhline(line, color="k", ls="--", lw=1.0)
        ax.set_ylabel(f"{foot} height [{unit}]")
        duty = float(np.mean(np.asarray(ref.contact)[:, i]))
        ax.text(0.995, 0.92, f"d = 1 fraction {duty:.2f}", transform=ax.transAxes, ha="right", va="top", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(
        handles=[
            Patch(color="#ffd9a8", label="d_i = 1 (on the ground)"),
            axes[0].lines[0],
            axes[0].lines[1],
        ],
        labels=["d_i = 1 (on the ground)", "foot height", f"threshold, gamma = {gamma:g}"],
        loc="upper left",
        fontsize=8,
        ncol=3,
    )
    what = "scaled foot height f_z(t)" if details.periodic else "foot height in the image"
    fig.suptitle(_title(ref, f"Contact reference from the {what}"))
    return fig


def motion_states(vel: np.ndarray, delta: float) -> np.ndarray:
    """Paper Fig. 5 states per sample of a (n, 2) velocity: 0 low speed (|v| < delta), 1 forward
    (v_x >= 0), 2 backward."""
    vel = np.asarray(vel, dtype=np.float64)
    speed = np.linalg.norm(vel, axis=-1)
    return np.where(speed < delta, 0, np.where(vel[..., 0] >= 0.0, 1, 2))


def motion_figure(ref: Reference, details: ReferenceDetails, cycles: int = 3) -> Figure:
    """Paper Fig. 5: each foot's forward trajectory, the background coloured by its motion state
    (low speed light green, forward dark green, backward white); gaits show ``cycles`` cycles."""
    m = _meta(ref)
    delta = float(m.get("delta", "nan"))
    foot = np.asarray(ref.foot, dtype=np.float64)
    vel = np.asarray(ref.foot_vel, dtype=np.float64)
    dt = float(ref.dt)
    if ref.periodic:
        foot = np.concatenate([foot] * cycles)
        vel = np.concatenate([vel] * cycles)
    t = np.arange(foot.shape[0]) * dt
    fig = _figure(12, 8)
    axes = fig.subplots(4, 1, sharex=True)
    colours = list(MOTION_COLOURS.values())
    for i, name in enumerate(FOOT_NAMES):
        ax = axes[i]
        ax.set_facecolor("0.92")
        st = motion_states(vel[:, i], delta)
        for k, c in enumerate(colours):
            _shade(ax, t, st == k, c)
        ax.plot(t, foot[:, i, 0], color="k", lw=1.5)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylabel(f"{name} x [m]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]" + (" (reference cycle repeated)" if ref.periodic else ""))
    axes[0].legend(
        handles=[Patch(facecolor=c, edgecolor="0.5", label=k) for k, c in MOTION_COLOURS.items()],
        loc="upper right",
        fontsize=8,
        ncol=3,
        title=f"|v| < delta = {delta:g} m/s is low speed",
        title_fontsize=8,
    )
    fig.suptitle(_title(ref, "Motion reference: foot trending by direction of the body-frame velocity"))
    return fig


def cycle_figure(ref: Reference, details: ReferenceDetails) -> Figure:
    """The folded gait cycle: f_i(phase) per axis (with the cycle-to-cycle spread) and the
    footfall diagram of d_i."""
    if not ref.periodic:
        raise ValueError("cycle_figure: aperiodic reference")
    from vian_jax.motion.reference import gait_summary

    foot = np.asarray(ref.foot, dtype=np.float64)
    n = foot.shape[0]
    ph = np.arange(n) / n
    fig = _figure(12, 8)
    gs = fig.add_gridspec(3, 1, height_ratios=[2, 2, 1.2])
    ax_x, ax_z, ax_c = fig.add_subplot(gs[0]), fig.add_subplot(gs[1]), fig.add_subplot(gs[2])
    labels, built = _foot_labels(ref), inferred_feet(ref)
    for i, name in enumerate(FOOT_NAMES):
        for ax, k in ((ax_x, 0), (ax_z, 1)):
            ax.plot(ph, foot[:, i, k], color=f"C{i}", lw=1.6, ls="--" if name in built else "-", label=labels[i])
            if details.cycle_std is not None:
                s = details.cycle_std[:, i, k]
                ax.fill_between(ph, foot[:, i, k] - s, foot[:, i, k] + s, color=f"C{i}", alpha=0.2, lw=0)
    ax_x.set_ylabel("forward x [m]")
    ax_z.set_ylabel("height z [m]")
    ax_x.legend(ncol=4, fontsize=8, loc="upper right")
    contact = np.asarray(ref.contact) > 0.5
    for i, name in enumerate(FOOT_NAMES):
        _shade_rows(ax_c, ph, contact[:, i], 3 - i, f"C{i}")
    ax_c.set_yticks(range(4), labels[::-1])
    ax_c.set_ylim(-0.6, 3.6)
    ax_c.set_xlabel("gait phase (0: FR touch-down)")
    ax_c.set_title("stance (d_i = 1)", fontsize=9)
    for ax in (ax_x, ax_z, ax_c):
        ax.set_xlim(0, 1)
        ax.grid(alpha=0.3)
    g = gait_summary(ref)
    fig.suptitle(
        _title(ref, "Reference gait cycle (mean over cycles, band: ±1 std across cycles)")
        + f"\nperiod {g.period:.3f} s, duty "
        + ", ".join(f"{a} {d:.2f}" for a, d in zip(FOOT_NAMES, g.duty))
        + "; footfalls "
        + " -> ".join(g.order)
    )
    return fig


def gait_figure(ref: Reference, details: ReferenceDetails | None = None, cycles: int = 2) -> Figure:
    """Gait diagram (Hildebrand style) of a one-cycle reference over ``cycles`` cycles: stance bars
    per foot, touch-downs by the contact (triangles) and by the end of the forward swing (crosses),
    duty factor and touch-down phase per foot, the footfall order, and any contradiction that
    :func:`vian_jax.motion.reference.gait_checks` finds (in red). ``details`` is not needed (accepted for
    the common signature)."""
    if not ref.periodic:
        raise ValueError("gait_figure: aperiodic reference")
    from vian_jax.motion.reference import forward_touchdowns, gait_summary

    g = gait_summary(ref)
    contact = np.asarray(ref.contact) > 0.5
    n = contact.shape[0]
    x = np.arange(n * cycles) / n
    td_x = forward_touchdowns(np.asarray(ref.foot, dtype=np.float64)[..., 0])
    fig = _figure(11, 3.6 + 0.3 * len(g.warnings))
    gs = fig.add_gridspec(2, 1, height_ratios=[3.6, 0.3 * len(g.warnings) + 1e-3])
    ax = fig.add_subplot(gs[0])
    for i, name in enumerate(FOOT_NAMES):
        row = 3 - i
        _shade_rows(ax, x, np.tile(contact[:, i], cycles), row, f"C{i}")
        for k in range(cycles):
            if np.isfinite(g.touchdown[i]):
                ax.plot(k + np.mod(g.touchdown[i] - g.touchdown[0], 1.0), row + 0.42, "v", color="k", ms=6)
            ax.plot(k + np.mod(td_x[i] - g.touchdown[0], 1.0), row + 0.42, "x", color="C3", ms=6)
        ax.text(cycles + 0.02, row, f"duty {g.duty[i]:.2f}\nphase {g.offsets[i]:.2f}", va="center", fontsize=8)
    ax.set_yticks(range(4), _foot_labels(ref)[::-1])
    ax.set_ylim(-0.6, 3.8)
    ax.set_xlim(0, cycles)
    ax.set_xlabel("gait cycles (0: FR touch-down)")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(
        handles=[
            Patch(color="0.5", label="stance (d_i = 1)"),
            ax.plot([], [], "v", color="k", label="touch-down (contact)")[0],
            ax.plot([], [], "x", color="C3", label="end of forward swing")[0],
        ],
        fontsize=8,
        loc="lower right",
        ncol=3,
    )
    m = _meta(ref)
    fig.suptitle(
        _title(ref, "Gait diagram")
        + f"\nperiod {g.period:.3f} s, contact by {m.get('contact', 'height')}; footfalls "
        + " -> ".join(g.order),
        fontsize=10,
    )
    note = fig.add_subplot(gs[1])
    note.axis("off")
    note.text(0.0, 1.0, "\n".join("warning: " + w for w in g.warnings), color="C3", fontsize=8, va="top", transform=note.transAxes)
    return fig


def _shade_rows(ax, x: np.ndarray, mask: np.ndarray, row: float, colour: str) -> None:
    half = 0.5 * (x[1] - x[0])
    m = np.concatenate([[False], mask, [False]])
    starts = np.nonzero(m[1:] & ~m[:-1])[0]
    stops = np.nonzero(~m[1:] & m[:-1])[0]
    for a, b in zip(starts, stops):
        ax.barh(row, (x[b - 1] + half) - (x[a] - half), left=x[a] - half, height=0.6, color=colour)


def keyframe_figure(ref: Reference, details: ReferenceDetails) -> Figure:
    """Aperiodic clips: beta_ref(t) and the mean joint angle theta_mean(t), key frames marked."""
    if details.theta_mean is None:
        raise ValueError("keyframe_figure: the reference has no key-frame details (a gait?)")
    t = details.t
    beta = details.beta - details.beta[0]
    keys = details.keyframe_frames
    fig = _figure(12, 6.5)
    ax_b, ax_t = fig.subplots(2, 1, sharex=True)
    ax_b.plot(t, beta, color="C0", lw=1.6)
    ax_b.set_ylabel("beta_ref [rad]")
    ax_t.plot(t, details.theta_mean, color="C1", lw=1.2)
    ax_t.set_ylabel("theta_mean [rad]\n(mean leg flexion)")
    ax_t.set_xlabel("time [s]")
    for ax, y in ((ax_b, beta), (ax_t, details.theta_mean)):
        for k in keys:
            ax.axvline(t[k], color="0.6", ls=":", lw=1.0, zorder=0)
        ax.plot(t[keys], y[keys], "o", color="C3", ms=6, label="key frame")
        ax.grid(alpha=0.3)
    for k in keys:
        ax_b.annotate(f"{t[k]:.2f}", (t[k], beta[k]), textcoords="offset points", xytext=(3, 6), fontsize=8)
    ax_b.legend(loc="upper left", fontsize=8)
    m = _meta(ref)
    fig.suptitle(
        _title(ref, "Body angle and key frames")
        + f"\ndelta_angle {m.get('keyframe_delta_angle', '?')} rad/frame², smoothing "
        f"{m.get('keyframe_smooth_frames', '?')} frames"
    )
    return fig


def reference_figures(ref: Reference, details: ReferenceDetails, out_dir: str | Path) -> list[Path]:
    """Writes the figures that apply to ``ref`` as PNGs into ``out_dir``; returns their paths.

    Gaits: decomposition_x.png, decomposition_z.png (X-11 only; paper Fig. 3), contact.png (Fig. 4),
    motion.png (Fig. 5), cycle.png, gait.png (gait diagram). Aperiodic clips: keyframes.png,
    contact.png, motion.png.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs: list[tuple[str, Figure]] = []
    if ref.periodic:
        if details.seasonal is not None:
            figs += [("decomposition_x", decomposition_figure(ref, details, 0))]
            figs += [("decomposition_z", decomposition_figure(ref, details, 1))]
        figs += [("cycle", cycle_figure(ref, details)), ("gait", gait_figure(ref, details))]
    else:
        figs += [("keyframes", keyframe_figure(ref, details))]
    figs += [("contact", contact_figure(ref, details)), ("motion", motion_figure(ref, details))]
    paths = []
    for name, fig in figs:
        p = out / f"{name}.png"
        fig.savefig(p)
        paths.append(p)
    return paths
