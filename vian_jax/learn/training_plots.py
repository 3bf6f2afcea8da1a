"""Training curves from a run's metrics.jsonl: the return and the selection's scores, each reward term,
throughput, and the PPO update's KL, learning rate, clip fraction and entropy (one point per epoch)."""

from __future__ import annotations

from pathlib import Path


def _column(rows: list[dict], key: str) -> list[float]:
    return [r.get(key, float("nan")) for r in rows]


def training_curves(metrics_jsonl: str | Path, out_png: str | Path) -> Path | None:
    """Plots, against env steps: the episode return with the selection's scores (`select/score`, the
    epochs evaluated during training), every `episode/reward/*` term, steps/s, the update's mean and
    largest KL, its learning rate, the clip fraction and the policy's entropy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vian_jax.learn.rundir import read_metrics

    rows = read_metrics(metrics_jsonl)
    if not rows:
        return None
    steps = [r["env_steps"] for r in rows]
    terms = sorted({k for r in rows for k in r if k.startswith("episode/reward/")})
    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    ax = axes[0, 0]
    ax.plot(steps, _column(rows, "episode/sum_reward"), marker=".")
    ax.set(title="episode return", xlabel="env steps")
    scored = [(r["env_steps"], r["select/score"]) for r in rows if "select/score" in r]
    if scored:
        twin = ax.twinx()
        twin.plot(*zip(*scored), "s--", color="tab:red", label="selection score")
        twin.set(ylabel="selection score", ylim=(-0.05, 1.05) if all(0 <= s <= 1 for _, s in scored) else None)
        twin.legend(loc="lower right", fontsize=7)
    for k in terms:
        axes[0, 1].plot(steps, _column(rows, k), marker=".", label=k.removeprefix("episode/reward/"))
    axes[0, 1].set(title="reward terms (per step)", xlabel="env steps")
    if terms:
        axes[0, 1].legend(fontsize=7)
    axes[0, 2].plot(steps, _column(rows, "sps"), marker=".")
    axes[0, 2].set(title="throughput", xlabel="env steps", ylabel="env steps/s")
    axes[1, 0].semilogy(steps, _column(rows, "loss/kl_mean"), marker=".", label="mean")
    axes[1, 0].semilogy(steps, _column(rows, "loss/kl_max"), marker=".", label="largest minibatch")
    axes[1, 0].set(title="KL divergence of the update", xlabel="env steps")
    axes[1, 0].legend(fontsize=7)
    axes[1, 1].semilogy(steps, _column(rows, "loss/learning_rate"), marker=".")
    axes[1, 1].set(title="learning rate", xlabel="env steps")
    axes[1, 2].plot(steps, _column(rows, "loss/clip_fraction"), marker=".", label="clip fraction")
    axes[1, 2].set(title="clip fraction and entropy", xlabel="env steps")
    entropy = axes[1, 2].twinx()
    entropy.plot(steps, _column(rows, "loss/entropy"), marker=".", color="tab:green", label="entropy")
    entropy.set(ylabel="entropy")
    axes[1, 2].legend(loc="upper left", fontsize=7)
    entropy.legend(loc="upper right", fontsize=7)
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return Path(out_png)
