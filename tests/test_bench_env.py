"""experiments/bench_env.py runs end to end on the CPU (tiny batch); it measures, so nothing here checks speed."""

from __future__ import annotations

import json

import pytest
from experiments_util import experiment_path, load_experiment

SCRIPT = experiment_path("bench_env")


def _load():
    return load_experiment("bench_env")


def test_env_overrides_parse_to_nested_dicts():
    bench = _load()
    assert bench.parse_env_overrides(["sim_dt=0.005", "reward.scales.motion=2", "steering.gain=0"]) == {
        "sim_dt": 0.005, "reward": {"scales": {"motion": 2}}, "steering": {"gain": 0}}
    with pytest.raises(SystemExit, match="expected KEY=VALUE"):
        bench.parse_env_overrides(["sim_dt"])


def test_bench_env_writes_rows_with_the_overridden_physics_step(tmp_path):
    bench = _load()
    out = tmp_path / "bench.json"
    assert bench.main(["--batches", "2", "--steps", "2", "--repeats", "1", "--rows", "gait", "raw",
                       "--env", "sim_dt=0.004", "--out", str(out)]) == 0  # the default is 0.005
    data = json.loads(out.read_text())
    assert data["meta"]["env_overrides"] == ["sim_dt=0.004"]
    rows = {r["row"]: r for r in data["results"]}
    assert set(rows) == {"gait", "raw"}
    assert rows["raw"]["substeps"] == 5 and rows["raw"]["sim_dt"] == pytest.approx(0.004)
    assert all(r["env_steps_per_s"] > 0 for r in rows.values())
