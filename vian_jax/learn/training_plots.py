"""Training curves from a run's metrics.jsonl: episode reward, each reward term, throughput."""

from __future__ import annotations

import json
from pathlib import Path


def training_curves(metrics_jsonl: str | Path, out_png: str | Path) -> Path | None:
    """Plots the episode return, every `episode/reward/*` term and steps/s against env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in Path(metrics_jsonl).read_text().splitlines() if line.strip()]
    if not rows:
        return None
    steps = [r["env_steps"] for r in rows]
    terms = sorted({k for r in rows for k in r if k.startswith("episode/reward/")})
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    axes[0].plot(steps, [r.get("episode/sum_reward", float("nan")) for r in rows], marker="o")
    axes[0].set(title="episode return", xlabel="env steps")
    for k in terms:
        axes[1].plot(steps, [r.get(k, float("nan")) for r in rows], marker=".", label=k.removeprefix("episode/reward/"))
    axes[1].set(title="reward terms (per step)", xlabel="env steps")
    if terms:
        axes[1].legend(fontsize=7)
    axes[2].plot(steps, [r["sps"] for r in rows], marker="o")
    axes[2].set(title="throughput", xlabel="env steps", ylabel="env steps/s")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return Path(out_png)
