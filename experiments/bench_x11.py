"""Benchmark: vian_jax.motion.x11 (vmapped, jitted) against the X-13ARIMA-SEATS binary, plus float32 drift.

For each period (default 12 and 17) and configuration (default: s3x5 / H13; auto: msr / automatic
Henderson), X-11 of N series x L samples (default 1000 x 256) runs as one jitted, vmapped call in
float32 and in float64: compile time (lower + compile) apart from the steady-state median of
several runs (block_until_ready). X-13 (which accepts only P = 4 or 12) runs the same P = 12 series,
one process per series, sequentially and with N concurrent workers. The run also measures how far
float32 drifts from float64 (relative error of D10..D13 over max |y|, and how many extreme-value /
automatic decisions flip) and checks JAX float64 against X-13 on every series X-13 ran.

    python experiments/bench_x11.py --out runs/bench_x11.json

Runs on whatever device JAX picks (CPU here, GPU unchanged). Prints a table; writes JSON to --out.

Scaling in the series length (the long-clip case of the reference pipeline: a few series of many
samples, float64, s3x5 and Henderson P + 1 as ``vian_jax.motion.period.decompose_on_frames`` runs it):

    python experiments/bench_x11.py --scaling 1000,10000,100000 --out runs/bench_x11_scaling.json

runs each length in its own process and reports wall time (compile + first run, then the median
of steady runs) and that process's peak resident memory.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from x13_oracle import find_x13, run_x13, x13_options  # noqa: E402

from vian_jax.motion import x11  # noqa: E402

CONFIGS = {
    "default": dict(seasonal_ma="s3x5", trend_ma=13),
    "auto": dict(seasonal_ma="msr", trend_ma=None),
}
MAIN = ("seasonal", "adjusted", "trend", "irregular")  # D10, D11, D12, D13


def make_series(count: int, length: int, period: int, seed: int) -> np.ndarray:
    """Trend + seasonal (random shape and amplitude) + noise of random level + a few outliers, (count, length)."""
    rng = np.random.default_rng(seed)
    t = np.arange(length, dtype=np.float64)
    out = np.empty((count, length))
    for i in range(count):
        ph = 2 * np.pi * t / period + rng.uniform(0, 2 * np.pi)
        seasonal = rng.uniform(2, 15) * (np.sin(ph) + rng.uniform(0, 0.6) * np.cos(2 * ph + rng.uniform(0, 6)))
        trend = 100 + rng.uniform(-0.2, 0.2) * t + rng.uniform(0, 8) * np.sin(t / rng.uniform(20, 80))
        noise = rng.uniform(0.2, 3.0)
        y = trend + seasonal + noise * rng.standard_normal(length)
        k = rng.integers(0, 6)
        y[rng.choice(length, k, replace=False)] += rng.choice([-1, 1], k) * rng.uniform(4, 10, k) * noise
        out[i] = y
    return out


def time_jax(y: np.ndarray, period: int, options: dict, repeats: int) -> tuple[dict, x11.X11Result]:
    fn = jax.jit(lambda s: x11.decompose(s, period, **options))
    yd = jax.device_put(jnp.asarray(y))
    t0 = time.perf_counter()
    compiled = fn.lower(yd).compile()
    compile_s = time.perf_counter() - t0
    res = jax.block_until_ready(compiled(yd))  # warm-up
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = jax.block_until_ready(compiled(yd))
        runs.append(time.perf_counter() - t0)
    return {"compile_s": compile_s, "run_median_s": statistics.median(runs), "runs_s": runs}, res


def categories(w: np.ndarray) -> np.ndarray:
    """Extreme-value decision per sample: 0 = extreme (w = 0), 1 = partial, 2 = full weight."""
    return np.where(w == 0, 0, np.where(w < 1, 1, 2))


def drift(r32: x11.X11Result, r64: x11.X11Result, y: np.ndarray) -> dict:
    scale = np.abs(y).max(axis=-1)
    rel = {}
    for name in MAIN:
        a = np.asarray(getattr(r32, name), dtype=np.float64)
        b = np.asarray(getattr(r64, name))
        rel[name] = np.abs(a - b).max(axis=-1) / scale
    flips = {}
    for tab in ("b17", "c17"):
        flips[tab] = (categories(np.asarray(r32.tables[tab])) != categories(np.asarray(r64.tables[tab]))).any(-1)
    flips["trend_lengths"] = (np.asarray(r32.trend_lengths) != np.asarray(r64.trend_lengths)).any(-1)
    flips["msr_filter"] = np.asarray(r32.msr_filter) != np.asarray(r64.msr_filter)
    anyflip = np.any(np.stack(list(flips.values())), axis=0)
    worst = np.max(np.stack(list(rel.values())), axis=0)
    out = {
        "series": int(y.shape[0]),
        "rel_err_max": {k: float(v.max()) for k, v in rel.items()},
        "rel_err_median": {k: float(np.median(v)) for k, v in rel.items()},
        "series_with_flip": {k: int(v.sum()) for k, v in flips.items()},
        "series_with_any_flip": int(anyflip.sum()),
        "rel_err_max_without_flip": float(worst[~anyflip].max()) if (~anyflip).any() else None,
        "rel_err_max_with_flip": float(worst[anyflip].max()) if anyflip.any() else None,
    }
    return out


def time_x13(y: np.ndarray, options: dict, workers: int, binary: str) -> dict:
    tables = ("d10", "d11", "d12", "d13")

    def one(s):
        return run_x13(s, 12, x13_options(**options), tables=tables, binary=binary)

    t0 = time.perf_counter()
    seq = [one(s) for s in y]
    seq_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    with cf.ThreadPoolExecutor(max_workers=workers) as pool:  # each task is its own X-13 process
        par = list(pool.map(one, y))
    par_s = time.perf_counter() - t0
    assert all(np.array_equal(a["d10"], b["d10"], equal_nan=True) for a, b in zip(seq, par))
    return {"series": int(y.shape[0]), "sequential_s": seq_s, "pool_s": par_s, "workers": workers, "results": seq}


def scaling_child(n: int, period: int, count: int, repeats: int) -> dict:
    """One length of the scaling run, in this process: X-11 of ``count`` series x ``n`` samples (float64)."""
    y = make_series(count, n, period, seed=n)
    t0 = time.perf_counter()
    with jax.enable_x64(True):
        opts = dict(seasonal_ma="s3x5", trend_ma=period + 1 if period % 2 == 0 else period + 2)
        res = jax.block_until_ready(x11.decompose(y, period, **opts).seasonal)
        first_s = time.perf_counter() - t0
        runs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = jax.block_until_ready(x11.decompose(y, period, **opts).seasonal)
            runs.append(time.perf_counter() - t0)
    assert np.all(np.isfinite(np.asarray(res)))
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return {"n": n, "period": period, "series": count, "first_call_s": first_s,
            "run_median_s": statistics.median(runs) if runs else None, "peak_rss_mib": peak_kib / 1024}


def scaling(lengths: list[int], period: int, count: int, repeats: int) -> list[dict]:
    """Run :func:`scaling_child` for every length in a fresh process (so peak memory is per length)."""
    rows = []
    for n in lengths:
        cmd = [sys.executable, __file__, "--scaling-child", str(n), "--scaling-period", str(period),
               "--scaling-series", str(count), "--repeats", str(repeats), "--out", os.devnull]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
            rows.append({"n": n, "period": period, "series": count, "error": tail, "process_s": wall})
        else:
            rows.append({**json.loads(proc.stdout.strip().splitlines()[-1]), "process_s": wall})
        r = rows[-1]
        if "error" in r:
            print(f"n={n:>7} failed: {r['error']}", flush=True)
        else:
            steady = r["run_median_s"] if r["run_median_s"] is not None else float("nan")
            print(f"n={n:>7} first call {r['first_call_s']:.2f} s, steady {steady:.3f} s, "
                  f"peak RSS {r['peak_rss_mib']:.0f} MiB", flush=True)
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="JSON output path")
    ap.add_argument("--n-series", type=int, default=1000)
    ap.add_argument("--length", type=int, default=256)
    ap.add_argument("--periods", default="12,17", help="comma-separated periods (X-13 runs only P = 12)")
    ap.add_argument("--configs", default="default,auto", help=f"comma-separated names from {sorted(CONFIGS)}")
    ap.add_argument("--repeats", type=int, default=5, help="steady-state runs (median reported)")
    ap.add_argument("--x13-series", type=int, default=None, help="series X-13 runs (default: all)")
    ap.add_argument("--workers", type=int, default=os.cpu_count(), help="concurrent X-13 processes")
    ap.add_argument("--no-x13", action="store_true", help="skip X-13")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scaling", default=None, help="comma-separated series lengths: run the scaling benchmark instead")
    ap.add_argument("--scaling-period", type=int, default=26, help="P of the scaling run (26: the dog trot at 60 fps)")
    ap.add_argument("--scaling-series", type=int, default=10, help="series per call in the scaling run")
    ap.add_argument("--scaling-child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scaling_child is not None:
        print(json.dumps(scaling_child(args.scaling_child, args.scaling_period, args.scaling_series, args.repeats)))
        return {}

    dev = jax.devices()[0]
    binary = None if args.no_x13 else find_x13()
    report: dict = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "command": "python " + " ".join([sys.argv[0]] + (argv if argv is not None else sys.argv[1:])),
        "device": f"{dev.platform}:{dev.device_kind}",
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores, {platform.platform()}",
        "versions": {"python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__,
                     "jaxlib": getattr(__import__("jaxlib"), "__version__", "?")},
        "n_series": args.n_series, "length": args.length, "x13_binary": binary, "cases": [],
    }
    if args.scaling:
        report.pop("cases")
        report.update(n_series=args.scaling_series, length=None, period=args.scaling_period)
        report["scaling"] = scaling([int(v) for v in args.scaling.split(",")], args.scaling_period,
                                    args.scaling_series, args.repeats)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=2))
        print(f"wrote {out}")
        return report
    rows = []
    for period in (int(p) for p in args.periods.split(",")):
        y = make_series(args.n_series, args.length, period, args.seed + period)
        for cname in args.configs.split(","):
            options = CONFIGS[cname]
            case: dict = {"period": period, "config": cname, "options": {k: v for k, v in options.items()}}
            t32, r32 = time_jax(y.astype(np.float32), period, options, args.repeats)
            with jax.enable_x64(True):
                t64, r64 = time_jax(y, period, options, args.repeats)
                r64 = jax.tree_util.tree_map(np.asarray, r64)
            r32 = jax.tree_util.tree_map(np.asarray, r32)
            case["jax_float32"], case["jax_float64"] = t32, t64
            case["float32_drift"] = drift(r32, r64, y)
            rows.append((period, cname, "JAX float32", t32["compile_s"], t32["run_median_s"], args.n_series))
            rows.append((period, cname, "JAX float64", t64["compile_s"], t64["run_median_s"], args.n_series))
            if binary is not None and period == 12:
                k = args.x13_series or args.n_series
                xt = time_x13(y[:k], options, args.workers, binary)
                res = xt.pop("results")
                agree = 0.0
                for i, ref in enumerate(res):
                    scale = np.abs(y[i]).max()
                    for name, tab in zip(MAIN, ("d10", "d11", "d12", "d13")):
                        diff = np.nanmax(np.abs(np.asarray(getattr(r64, name))[i] - ref[tab])) / scale
                        agree = max(agree, float(diff))
                xt["jax_float64_vs_x13_max_rel_diff"] = agree
                case["x13"] = xt
                scale_to_all = args.n_series / k
                rows.append((period, cname, "X-13 sequential", None, xt["sequential_s"] * scale_to_all, k))
                rows.append((period, cname, f"X-13 {args.workers} workers", None, xt["pool_s"] * scale_to_all, k))
            report["cases"].append(case)

    print(f"\nX-11 of {args.n_series} series x {args.length} samples on {report['device']} ({report['machine']})")
    print(f"{'P':>3} {'config':8} {'engine':18} {'compile s':>10} {'run s':>10} {'ms/series':>10}  note")
    for period, cname, eng, comp, run, k in rows:
        note = "" if k == args.n_series else f"measured on {k} series, scaled to {args.n_series}"
        comp_s = f"{comp:10.2f}" if comp is not None else f"{'-':>10}"
        print(f"{period:3d} {cname:8} {eng:18} {comp_s} {run:10.3f} {1e3 * run / args.n_series:10.3f}  {note}")
    for case in report["cases"]:
        d = case["float32_drift"]
        x = case.get("x13", {})
        print(f"P={case['period']} {case['config']}: float32 vs float64 max rel err "
              + " ".join(f"{k}={v:.1e}" for k, v in d["rel_err_max"].items())
              + f"; series with a flipped decision {d['series_with_any_flip']}/{d['series']} {d['series_with_flip']}"
              + (f"; JAX float64 vs X-13 max rel diff {x['jax_float64_vs_x13_max_rel_diff']:.1e}" if x else ""))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(f"wrote {out}")
    return report


if __name__ == "__main__":
    main()
