"""Reproduce the paper's Table II: RL, X11 and VIAN on the dog and the horse on several seeds, in MJX and
in the MuJoCo C engine, with the backflip's row and a significance line per gait.

    python experiments/paper_table.py [--out docs/paper_table.md] [--runs runs/paper_table] [--rows ROW...]
        [--seeds 0 1 2 3 4] [--flip-seeds 0 1 2] [--par 5] [--part K/N] [HYDRA_OVERRIDES...]
    python experiments/paper_table.py --out table.md --from-runs RUN_DIR... [--stored] [HYDRA_OVERRIDES...]

A row is VARIANT:CLIP[:INDEX] (a variant of vian, rl, rl_folded, x11; a clip, horse, dog or a keypoint
file such as real_clips/dog_pace.csv with mapping=vian among the overrides; the reference indexing,
cycle or time, default the variant's own: time for rl) or `backflip` (task=backflip). The default rows
are the paper's: RL, X11 and VIAN on each clip, and the backflip. Each (row, seed) is one job of
`vian_jax.learn.sweep.run_jobs`: its own ``python -m vian_jax.train`` process, `--par` at a time on
the one GPU, then its evaluation in the C engine (``python -m vian_jax.evaluate RUN engine=mujoco``, on
the CPU). The X11 rows play the X-11 reference open loop (variant=x11 trains nothing, has no policy to
deploy, so no C-engine evaluation) and run once. `--part K/N` runs the K-th of N near-equal parts of
the jobs (in the order clip, seed, row), for machines that limit a call's time. Extra arguments are
Hydra overrides given to every job (``preset=smoke`` for a CPU check).

The table (`format_table`): per row the mean and min-max over its seeds of success, speed, stamp and
movement (the backflip: success, rotation, settled tilt, crash rate, angle consistency), in MJX
(eval.json) and in the C engine (eval_engine-mujoco.json), the paper's numbers beside them; a header
with the card, the dates, commit and versions the runs recorded (timings.json) and the commands that
made them (RUN/paper_table.json, written when a job ends); per gait the difference VIAN - RL in success
and speed with a hierarchical bootstrap interval over seeds and trials (`bootstrap_difference`). It
goes between the markers `BEGIN` and `END` of `--out` when the file has them (the rest of the file is
kept), else it is the whole file; a JSON file beside it holds every run's numbers by row.

`--from-runs` trains nothing: run folders (or folders holding run folders) make the rows, so runs
trained on a GPU can be tabulated on any machine. With `--stored` it reads each folder's own results:
the same table as the one written after training, number for number. Without it the MJX column is a
new evaluation of each folder (its config.yaml, with the overrides applied on top, e.g.
``env.steering.gain=0``), written beside the run's eval.json (eval_paper_table.json, or
eval_<overrides>.json), and the C-engine column is the stored one where no override was given.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

# Rollout videos render headless; MuJoCo picks its OpenGL backend when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

PAPER = {  # (success, speed m/s, stamp, movement) from the paper's Table II
    ("rl", "dog"): (0.55, 0.21, 0.16, 0.37),
    ("x11", "dog"): (0.0, 0.05, 0.2, 0.52),
    ("vian", "dog"): (0.8, 0.32, 0.21, 0.36),
    ("rl", "horse"): (0.55, 0.42, 0.06, 0.41),
    ("x11", "horse"): (0.0, -0.02, 0.12, 0.29),
    ("vian", "horse"): (0.75, 0.48, 0.08, 0.42),
}
#: What the paper says of its backflip (Section IV, Fig. 10 and 11): no number, a claim.
PAPER_BACKFLIP = ("learned from a few key frames of the video and transferred to the real robot; \"the first time"
                  " an agile robot has completed the backflip task with DRL\" (no success rate given)")
#: The default rows: the paper's Table II (RL, X11, VIAN per clip, each variant's own indexing) and the backflip.
DEFAULT_ROWS = ("rl:dog", "x11:dog", "vian:dog", "rl:horse", "x11:horse", "vian:horse", "backflip")
#: Order of the rows in the table: per clip the paper's types, with both reference indexings, then the others.
ORDER = [(v, g, i) for g in ("dog", "horse") for v, i in
         (("rl", "time"), ("rl_folded", "cycle"), ("x11", "cycle"), ("x11", "time"), ("vian", "cycle"), ("vian", "time"))]
#: The measures of each task's rows (keys of eval.json), their column titles and decimals.
MEASURES = {
    "gait": (("success_rate", "Success rate", 2), ("mean_speed", "Speed (m/s)", 3),
             ("mean_stamp_consistency", "Stamp", 3), ("mean_movement_consistency", "Movement", 3)),
    "backflip": (("success_rate", "Success rate", 2), ("mean_max_rotation", "Max rotation (rad)", 2),
                 ("mean_settled_tilt", "Settled tilt (rad)", 3), ("crash_rate", "Crash rate", 2),
                 ("mean_angle_consistency", "Angle consistency", 3)),
}
#: The result files of the two engines in a run folder.
ENGINES = (("mjx", "MJX", "eval.json"), ("c_engine", "C engine", "eval_engine-mujoco.json"))
#: The record this script leaves in each run folder it made: the command and the date.
RECORD = "paper_table.json"
#: The markers of the table's block in `--out`.
BEGIN = "<!-- paper_table.py: begin (written by experiments/paper_table.py up to the end marker) -->"
END = "<!-- paper_table.py: end -->"
#: The significance lines' bootstrap: resamples and the resampler's seed.
BOOTSTRAP = {"n_boot": 10_000, "seed": 0, "level": 0.95}
GAITS = {"horse_walk": "horse", "dog_trot": "dog"}


def clip_name(clip: str) -> str:
    """Row name of a clip: horse / dog for the built-in gaits, else the file's stem (backflip)."""
    return GAITS.get(clip, Path(str(clip)).stem)


def parse_row(text: str) -> tuple[str, str, str | None]:
    """VARIANT:CLIP[:INDEX] -> (variant, clip, index or None: the variant's own); `backflip` ->
    ("vian", "backflip", None)."""
    from vian_jax import config as config_lib

    if text == "backflip":
        return "vian", "backflip", None
    parts = text.split(":")
    if len(parts) not in (2, 3) or parts[0] not in config_lib.VARIANTS or (len(parts) == 3 and parts[2] not in config_lib.INDEXES):
        raise ValueError(f"paper_table.py --rows {text!r}: expected backflip or VARIANT:CLIP[:INDEX] with VARIANT one of "
                         f"{config_lib.VARIANTS} and INDEX one of {config_lib.INDEXES}")
    return parts[0], parts[1], parts[2] if len(parts) == 3 else None


def clip_overrides(clip: str) -> list[str]:
    """Hydra overrides that select `clip`: gait=<g> for the built-in gaits, task=backflip for the
    backflip, clip=<path> otherwise."""
    if clip == "backflip":
        return ["task=backflip"]
    return [f"gait={clip}"] if clip in GAITS.values() else [f"clip={clip}"]


def parse_part(text: str) -> tuple[int, int]:
    """'K/N' -> (K, N) with 1 <= K <= N."""
    try:
        k, n = (int(x) for x in text.split("/"))
    except ValueError:
        k = n = 0
    if not 1 <= k <= n:
        raise ValueError(f"paper_table.py --part {text!r}: expected K/N with 1 <= K <= N, e.g. 1/3")
    return k, n


def split_part(items: list, k: int, n: int) -> list:
    """The K-th (1-based) of N contiguous parts of `items`, their sizes differing by at most one (the
    first parts the larger): 20 jobs in 3 parts are 7, 7 and 6."""
    size, extra = divmod(len(items), n)
    start = (k - 1) * size + min(k - 1, extra)
    return items[start:start + size + (1 if k <= extra else 0)]


def plan_jobs(rows: Sequence[str], seeds: Sequence[int], flip_seeds: Sequence[int], runs_dir: Path,
              overrides: Sequence[str]) -> list:
    """One `vian_jax.learn.sweep.Job` per (row, seed): the X11 rows once (seeds[0]: nothing is trained),
    the backflip on `flip_seeds`, the others on `seeds`; ordered by clip, seed, then row (so that the
    parts of `--part` hold both variants of a clip's seeds). Every configuration is composed and
    checked here, before anything runs."""
    from vian_jax import config as config_lib
    from vian_jax.learn import sweep

    parsed = [parse_row(r) for r in rows]
    clips = list(dict.fromkeys(clip for _, clip, _ in parsed))
    keyed = []
    for rank, (variant, clip, index) in enumerate(parsed):
        row_seeds = seeds[:1] if variant == "x11" else flip_seeds if clip == "backflip" else seeds
        for seed in row_seeds:
            over = [*clip_overrides(clip), f"variant={variant}", f"seed={seed}"]
            if index is not None:
                over.append(f"reference.index={index}")
            over += list(overrides)
            cfg = config_lib.compose(over)
            config_lib.validate(cfg, check_paths=True)
            name = f"{clip_name(cfg.clip)}_{variant}_{config_lib.reference_index(cfg)}"
            name += "" if variant == "x11" else f"_seed-{seed}"
            keyed.append(((clips.index(clip), seed if variant != "x11" else -1, rank),
                          sweep.Job(overrides=over, run_dir=runs_dir / name, log=runs_dir / "logs" / f"{name}.log")))
    return [job for _, job in sorted(keyed, key=lambda kv: kv[0])]


def finished(job) -> bool:
    """Whether `job` (run by `run_jobs` with c_engine) has ended: its training failed, or its C-engine
    evaluation ran or was skipped."""
    return job.returncode is not None and (job.returncode != 0 or job.c_engine_returncode is not None
                                           or job.c_engine_skipped is not None)


def record_runs(jobs: Sequence, command: str, par: int, written: set[str]) -> None:
    """RUN/paper_table.json for each job that has ended with a run folder and has none yet (its name
    then in `written`): the command, the UTC date it ended, the trainings at once and its exit codes.
    Called as each job ends, so that a call cut off at its time limit keeps the records of the runs it made."""
    for job in jobs:
        if str(job.run_dir) in written or not finished(job) or not (job.run_dir / "config.yaml").is_file():
            continue
        (job.run_dir / RECORD).write_text(json.dumps({
            "command": command, "date": time.strftime("%Y-%m-%d", time.gmtime()), "at_once": par,
            "returncode": job.returncode, "c_engine_returncode": job.c_engine_returncode,
            "c_engine_skipped": job.c_engine_skipped}, indent=1) + "\n")
        written.add(str(job.run_dir))


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def read_run(run_dir: Path, mjx: dict | None = None, c_engine: bool = True) -> dict:
    """What the table reads of one run folder: its row (task, variant, clip, index), seed, both engines'
    results (`mjx` in place of eval.json when given; `c_engine` False: none), timings.json and the
    record this script left."""
    from vian_jax import config as config_lib
    from vian_jax.learn import runs

    if not (run_dir / "config.yaml").is_file():
        raise FileNotFoundError(f"paper_table.py --from-runs: {run_dir}/config.yaml not found (not a run folder)")
    cfg = runs.load_config(run_dir)
    if cfg.task not in MEASURES:
        raise ValueError(f"paper_table.py --from-runs: {run_dir} is task={cfg.task}: the table has {', '.join(MEASURES)}")
    results = {"mjx": mjx if mjx is not None else _read_json(run_dir / "eval.json"),
               "c_engine": _read_json(run_dir / ENGINES[1][2]) if c_engine else None}
    if results["mjx"] is None:
        raise FileNotFoundError(f"paper_table.py --from-runs: {run_dir}/eval.json not found (the run was not evaluated)")
    return {"run": run_dir.name, "task": cfg.task, "row": [cfg.variant, clip_name(cfg.clip), config_lib.reference_index(cfg)],
            "seed": cfg.seed, **results, "timings": _read_json(run_dir / "timings.json") or {},
            "record": _read_json(run_dir / RECORD) or {}}


def evaluate_runs(run_dirs: list[Path], overrides: list[str], stored: bool = False) -> tuple[list[dict], list[str]]:
    """Each run folder read (`read_run`), with `stored` as it is, else evaluated again in MJX first (its
    config.yaml plus `overrides`; never over its eval.json). Returns the records and, with `stored`,
    the folders left out as not evaluated (a training that failed or was cut off: no eval.json)."""
    from vian_jax.learn import evaluate, runs

    records, left_out = [], []
    for run_dir in run_dirs:
        if stored and (run_dir / "config.yaml").is_file() and not (run_dir / "eval.json").is_file():
            left_out.append(run_dir.name)
            print(f"[paper_table] {run_dir}: no eval.json (the run was not evaluated): left out", flush=True)
            continue
        if stored or not (run_dir / "config.yaml").is_file():  # (read_run names a folder that is no run)
            records.append(read_run(run_dir))
            continue
        cfg = runs.load_config(run_dir, overrides)
        runs.use_compilation_cache(cfg.compilation_cache)  # runs of one clip and network share the compiled rollout
        out = runs.results_path(run_dir, overrides) if overrides else run_dir / "eval_paper_table.json"
        res = evaluate.evaluate(run_dir, cfg=cfg, out=out, overrides=overrides)
        records.append(read_run(run_dir, mjx=res, c_engine=not overrides))
    return records, left_out


def row_key(record: dict) -> tuple[str, str, str, str]:
    return (record["task"], *record["row"])


def group_rows(records: list[dict]) -> list[tuple[tuple[str, str, str, str], list[dict]]]:
    """Records grouped by row (task, variant, clip, index), each row's runs by seed: the gaits' rows in
    ORDER first, then the other gait rows as they came, then the backflip's."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(row_key(r), []).append(r)
    rank = {row: k for k, row in enumerate(ORDER)}
    order = sorted(groups, key=lambda key: (key[0] != "gait", rank.get(key[1:], len(rank))))
    return [(key, sorted(groups[key], key=lambda r: (r["seed"] is None, r["seed"], r["run"]))) for key in order]


def spread(values: Sequence[float | None]) -> dict | None:
    """Mean, min and max of the values that are there (None where none is)."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return None
    return {"mean": float(np.mean(v)), "min": min(v), "max": max(v), "n": len(v)}


def format_cell(stats: dict | None, digits: int) -> str:
    """'mean (min–max)' over the runs, 'mean' for one run or where all agree, '-' for none."""
    if stats is None:
        return "-"
    mean = f"{stats['mean']:.{digits}f}"
    if stats["n"] == 1 or stats["min"] == stats["max"]:
        return mean
    return f"{mean} ({stats['min']:.{digits}f}–{stats['max']:.{digits}f})"


def row_title(variant: str, clip: str) -> str:
    """Table II's type names: RL(dog), X11(horse), VIAN(...), RL-folded(...)."""
    name = {"vian": "VIAN", "rl": "RL", "rl_folded": "RL-folded", "x11": "X11"}[variant]
    return f"{name}({clip})"


def _seeds(runs: list[dict]) -> str:
    seeds = [r["seed"] for r in runs]
    if runs[0]["row"][0] == "x11":
        return "open loop"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 1:
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


# --------------------------------------------------------------------------------------------- #
# Significance: a hierarchical bootstrap over seeds, then each seed's trials


def hierarchical_means(groups: Sequence[Sequence[float]], n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """`n_boot` resampled means of `groups` (one sequence of trial values per seed): each resample draws
    len(groups) seeds with replacement, then for each drawn seed as many of its trials with replacement
    as it has, and averages the drawn seeds' trial means."""
    if not groups or any(len(g) == 0 for g in groups):
        raise ValueError("hierarchical_means: expected at least one seed, each with at least one trial")
    counts = np.array([len(g) for g in groups])
    values = np.zeros((len(groups), counts.max()))
    for j, g in enumerate(groups):
        values[j, :len(g)] = np.asarray(g, dtype=np.float64)
    seed_idx = rng.integers(0, len(groups), size=(n_boot, len(groups)))  # the seeds drawn
    n = counts[seed_idx]  # each drawn seed's number of trials
    trial_idx = (rng.random((n_boot, len(groups), counts.max())) * n[..., None]).astype(np.int64)
    drawn = values[seed_idx[..., None], np.minimum(trial_idx, counts.max() - 1)]
    kept = np.arange(counts.max()) < n[..., None]  # a seed with fewer trials than the most uses its first n draws
    return ((drawn * kept).sum(axis=-1) / n).mean(axis=-1)


def bootstrap_difference(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]], n_boot: int = 10_000,
                         seed: int = 0, level: float = 0.95) -> dict:
    """The difference mean(a) - mean(b), where a row's mean is the mean over its seeds of each seed's
    trial mean (the table's mean over seeds), with its `level` percentile interval from `n_boot`
    hierarchical resamples of each (`hierarchical_means`: seeds, then each seed's trials), a's drawn
    before b's from one generator seeded with `seed`."""
    point = float(np.mean([np.mean(g) for g in a]) - np.mean([np.mean(g) for g in b]))
    rng = np.random.default_rng(seed)
    diffs = hierarchical_means(a, n_boot, rng) - hierarchical_means(b, n_boot, rng)
    low, high = np.quantile(diffs, [(1 - level) / 2, (1 + level) / 2])
    return {"difference": point, "low": float(low), "high": float(high), "level": level, "n_boot": n_boot, "seed": seed,
            "seeds": [len(a), len(b)]}


def trial_values(runs: list[dict], engine: str, key: str) -> list[list[float]] | None:
    """Per run its trials' `key` (success as 0/1) in `engine`'s results; None when a run has none."""
    out = []
    for r in runs:
        trials = (r[engine] or {}).get("trials")
        if not trials:
            return None
        out.append([float(t[key]) for t in trials])
    return out


def significance(groups: list[tuple[tuple, list[dict]]]) -> list[dict]:
    """Per gait clip with both a VIAN (cycle) and an RL (time) row: VIAN - RL in success and speed, per
    engine where every run of both rows has its trials (`bootstrap_difference`)."""
    rows = {key: runs for key, runs in groups}
    out = []
    for clip in dict.fromkeys(key[2] for key in rows if key[0] == "gait"):
        vian, rl = rows.get(("gait", "vian", clip, "cycle")), rows.get(("gait", "rl", clip, "time"))
        if not vian or not rl:
            continue
        line = {"clip": clip, "seeds": [len(vian), len(rl)], "engines": {}}
        for engine, _, _ in ENGINES:
            found = {}
            for measure, key in (("success", "success"), ("speed", "speed")):
                a, b = trial_values(vian, engine, key), trial_values(rl, engine, key)
                if a is not None and b is not None:
                    found[measure] = bootstrap_difference(a, b, **BOOTSTRAP)
            if found:
                line["engines"][engine] = found
        out.append(line)
    return out


def _signed(x: float, digits: int) -> str:
    text = f"{x:+.{digits}f}"
    return text.replace("-", "+") if float(text) == 0 else text  # no "-0.00"


def _interval(d: dict, digits: int, unit: str = "") -> str:
    where = ("above 0" if d["low"] > 0 else "below 0" if d["high"] < 0 else "includes 0")
    return (f"{_signed(d['difference'], digits)}{unit} ({d['level']:.0%} interval {_signed(d['low'], digits)} to "
            f"{_signed(d['high'], digits)}: {where})")


def format_significance(line: dict) -> str:
    """One line: VIAN - RL on a clip, per engine success and speed with their intervals, the paper's beside."""
    names = dict((e, title) for e, title, _ in ENGINES)
    parts = []
    for engine, found in line["engines"].items():
        cells = []
        if "success" in found:
            cells.append(f"success {_interval(found['success'], 2)}")
        if "speed" in found:
            cells.append(f"speed {_interval(found['speed'], 3, ' m/s')}")
        parts.append(f"{names[engine]}: " + ", ".join(cells))
    paper = ""
    if ("vian", line["clip"]) in PAPER and ("rl", line["clip"]) in PAPER:
        v, r = PAPER[("vian", line["clip"])], PAPER[("rl", line["clip"])]
        paper = f"; the paper: success {v[0] - r[0]:+.2f}, speed {v[1] - r[1]:+.2f} m/s"
    return (f"- **VIAN - RL ({line['clip']})**, {line['seeds'][0]} and {line['seeds'][1]} seeds: "
            + ("; ".join(parts) or "no trials recorded") + paper + ".")


# --------------------------------------------------------------------------------------------- #
# The table


def _header(records: list[dict]) -> list[str]:
    """Card, dates, trainings at once, commit, versions and commands, as the runs recorded them."""
    def seen(values) -> str:
        values = sorted({str(v) for v in values if v not in (None, "")})
        return ", ".join(values) or "not recorded"

    timings = [r["timings"] for r in records]
    names = sorted({k for t in timings for k in t.get("versions") or {}})
    versions = []
    for name in names:
        vals = {str((t.get("versions") or {}).get(name)) for t in timings}
        versions.append(f"{name} {' / '.join(sorted(vals))}")
    commands = sorted({r["record"]["command"] for r in records if r["record"].get("command")})
    bare = sum(1 for r in records if not r["record"].get("command"))
    lines = [f"- Card: {seen(t.get('device') for t in timings)}; trainings at once: "
             f"{seen(r['record'].get('at_once') for r in records)}",
             f"- Date (UTC): {seen(r['record'].get('date') for r in records)}",
             f"- Commit: {seen(t.get('commit') for t in timings)}",
             f"- Versions: {', '.join(versions) or 'not recorded'}",
             "- Commands:", ""]
    lines += [f"      {c}" for c in commands]
    if bare:
        lines.append(f"      ({bare} run folder{'s' * (bare > 1)} made without this script: command not recorded)")
    return lines + [""]


def _trials(records: list[dict], engine: str) -> str:
    counts = sorted({int(r[engine]["num_trials"]) for r in records if r[engine] and "num_trials" in r[engine]})
    return "/".join(map(str, counts)) or "no"


def format_table(records: list[dict], left_out: Sequence[str] = ()) -> tuple[str, dict]:
    """The table's Markdown (between BEGIN and END) and its JSON (every run's numbers by row, the
    significance) for `records` (`read_run`); `left_out`: run folders named in a note as not evaluated."""
    groups = group_rows(records)
    lines = [BEGIN, "", *_header(records),
             f"Per row the mean (min–max) over its seeds; each run evaluated on {_trials(records, 'mjx')} randomized trials "
             f"in MJX (eval.json) and {_trials(records, 'c_engine')} in the C engine (eval_engine-mujoco.json). "
             "The X11 rows play the X-11 reference open loop: no training, no policy to deploy in the C engine. "
             "Regenerate with `python experiments/paper_table.py --out OUT --from-runs RUN_DIR... --stored`.", ""]
    for task in MEASURES:
        rows = [(key, runs) for key, runs in groups if key[0] == task]
        if not rows:
            continue
        paper_title = ("Paper (success / speed / stamp / movement)" if task == "gait" else "Paper")
        lines += ["| Type | Reference | Seeds | Engine | " + " | ".join(t for _, t, _ in MEASURES[task]) + f" | {paper_title} |",
                  "|---|---|---|---|" + "---|" * len(MEASURES[task]) + "---|"]
        for (_, variant, clip, index), runs in rows:
            for engine, title, _ in ENGINES:
                cells = [format_cell(spread([(r[engine] or {}).get(k) for r in runs]), digits) for k, _, digits in MEASURES[task]]
                if engine == "c_engine" and all(c == "-" for c in cells):
                    cells = ["not run (open loop, no policy)" if variant == "x11" else "not measured"] + ["-"] * (len(cells) - 1)
                if task == "gait":
                    paper = " / ".join(map(str, PAPER[(variant, clip)])) if (variant, clip) in PAPER else "-"
                else:
                    paper = PAPER_BACKFLIP
                first = engine == "mjx"
                lines.append(f"| {row_title(variant, clip) if first else ''} | {index if first and task == 'gait' else ''} | "
                             f"{_seeds(runs) if first else ''} | {title} | " + " | ".join(cells) + f" | {paper if first else ''} |")
        lines.append("")
    sig = significance(groups)
    if sig:
        lines += [f"Significance (bootstrap: the seeds resampled, then each drawn seed's trials; {BOOTSTRAP['n_boot']} "
                  f"resamples, generator seed {BOOTSTRAP['seed']}; `bootstrap_difference`):", ""]
        lines += [format_significance(s) for s in sig] + [""]
    for key, runs in groups:
        notes = [f"{r['run']}: {r['record']['c_engine_skipped']}" for r in runs
                 if r["record"].get("c_engine_skipped") and key[1] != "x11"]
        notes += [f"{r['run']}: {step} failed ({cause})" for r in runs for step, cause in (r["timings"].get("failed_steps") or {}).items()]
        lines += [f"- {row_title(key[1], key[2])}: {n}" for n in notes]
    if left_out:
        lines.append(f"- Left out, not evaluated (no eval.json): {', '.join(sorted(left_out))}")
    lines.append(END)
    data = {"rows": [{"row": ":".join(key), "runs": [{k: r[k] for k in ("run", "seed")} | {
                engine: None if r[engine] is None else {k: r[engine].get(k) for k, _, _ in MEASURES[key[0]]}
                for engine, _, _ in ENGINES} for r in runs]} for key, runs in groups],
            "significance": sig, "left_out": sorted(left_out)}
    return "\n".join(lines) + "\n", data


def write_table(out: str | Path, records: list[dict], left_out: Sequence[str] = ()) -> str:
    """Writes the table to `out` (between its BEGIN and END markers when it has them, the rest kept;
    else the whole file) and its JSON beside it; returns the table."""
    out = Path(out)
    text, data = format_table(records, left_out)
    old = out.read_text() if out.is_file() else ""
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        full = head + text.rstrip("\n") + rest.split(END, 1)[1]
    else:
        full = text
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(full)
    out.with_suffix(".json").write_text(json.dumps(data, indent=1) + "\n")
    print(text)
    return text


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="paper_table.md", help="markdown output (its block between the markers)")
    parser.add_argument("--runs", default="runs/paper_table", help="folder for the run folders")
    parser.add_argument("--rows", nargs="+", default=list(DEFAULT_ROWS),
                        help="rows to run, e.g. vian:horse rl:horse:time x11:dog backflip (default: the paper's)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], help="training seeds of each learned gait row")
    parser.add_argument("--flip-seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds of the backflip")
    parser.add_argument("--par", type=int, default=5, help="trainings at once on the GPU")
    parser.add_argument("--part", default=None, metavar="K/N", help="run only the K-th of N parts of the jobs")
    parser.add_argument("--from-runs", nargs="+", default=None, metavar="RUN_DIR",
                        help="tabulate these run folders (or the run folders under them) instead of training")
    parser.add_argument("--stored", action="store_true", help="with --from-runs: read each folder's own results")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = parser.parse_args(argv)
    # overrides given after --rows: argparse reads them as rows
    args.overrides = [r for r in args.rows if "=" in r] + args.overrides
    args.rows = [r for r in args.rows if "=" not in r]
    if args.stored and (not args.from_runs or args.overrides):
        parser.error("--stored reads the folders' own eval.json: it needs --from-runs and takes no overrides")
    from vian_jax.learn import sweep

    try:
        if args.from_runs:
            found = sweep.find_runs(args.from_runs)
            if not found:
                raise FileNotFoundError(f"paper_table.py --from-runs {' '.join(args.from_runs)}: no run folder (a folder"
                                        " with config.yaml) there")
            write_table(args.out, *evaluate_runs(found, args.overrides, stored=args.stored))
            return 0
        if args.par < 1:
            raise ValueError(f"paper_table.py --par {args.par}: expected a number of trainings at a time >= 1")
        jobs = plan_jobs(args.rows, args.seeds, args.flip_seeds, Path(args.runs), args.overrides)
        if args.part:
            jobs = split_part(jobs, *parse_part(args.part))
        taken = [str(j.run_dir) for j in jobs if j.run_dir.exists()]
        if taken:
            raise ValueError(f"paper_table.py: run folders exist already: {', '.join(taken)} (choose another --runs)")
    except (ValueError, FileNotFoundError) as err:
        parser.exit(2, f"[vian_jax] error: {err}\n")
    print(f"[paper_table] {len(jobs)} jobs, {min(args.par, len(jobs))} at a time: "
          + ", ".join(j.run_dir.name for j in jobs), flush=True)
    command, written, at_once = shlex.join(["python", "experiments/paper_table.py", *argv]), set(), min(args.par, len(jobs))

    def echo(line: str) -> None:
        print(line, flush=True)
        record_runs(jobs, command, at_once, written)

    sweep.run_jobs(jobs, par=args.par, c_engine=True, echo=echo)
    made = [j.run_dir for j in jobs if (j.run_dir / "config.yaml").is_file()]
    if made:
        write_table(args.out, *evaluate_runs(made, [], stored=True))
    failed = [j for j in jobs if j.returncode != 0 or j.c_engine_returncode not in (None, 0)]
    for j in failed:
        print(f"[paper_table] FAILED {j.run_dir.name}: see {j.log}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
