"""benchmarks/throughput.py's orchestration (the measurements themselves need a GPU to mean
anything): a raw-only grid writes its rows without training a headline, which
merge_throughput.py then takes as a grid; a grid with tasks heads the file with its row."""

from __future__ import annotations

import json
import sys

import pytest
from bench_scripts import benchmark_script

throughput = benchmark_script("throughput")
merge_throughput = benchmark_script("merge_throughput")

RAW = {"task": "wall_backflip", "impl": "warp", "num_envs": 8192, "raw_physics_steps_per_s": 1e7}
TRAINED = {"task": "running_jump", "impl": "warp", "num_envs": 8192, "train_env_steps_per_s": 1e6}


def run_main(monkeypatch, tmp_path, args: list[str], rows: list[dict]) -> dict:
    out = tmp_path / "throughput.json"
    monkeypatch.setattr(throughput, "grid_rows", lambda a, save: rows)
    monkeypatch.setattr(sys, "argv", ["throughput.py", *args, "--out", str(out)])
    throughput.main()
    return json.loads(out.read_text())


def test_a_raw_only_grid_trains_no_headline_and_merges_as_a_grid(monkeypatch, tmp_path):
    monkeypatch.setattr(throughput, "measure", lambda *a: pytest.fail("a raw-only grid trained"))
    args = ["--grid", "--tasks", "", "--raw-tasks", "wall_backflip", "--impls", "warp"]
    result = run_main(monkeypatch, tmp_path, args, [RAW])
    assert result["rows"] == [RAW] and "train_env_steps_per_s" not in result
    assert "--raw-tasks wall_backflip" in result["command"]
    headline = {"device": result["device"], "date": "2026-12-25", **TRAINED}
    merged = merge_throughput.merge(headline, [("raw.json", result)], "head.json")
    assert [(r["task"], r["source"]) for r in merged["rows"]] == [
        ("running_jump", "head.json"),
        ("wall_backflip", "raw.json"),
    ]


def test_a_grid_with_tasks_is_headed_by_its_row_for_the_asked_task(monkeypatch, tmp_path):
    monkeypatch.setattr(throughput, "measure", lambda *a: pytest.fail("the grid has the row"))
    args = ["--grid", "--task", "running_jump", "--impl", "warp", "--tasks", "running_jump"]
    result = run_main(monkeypatch, tmp_path, args, [TRAINED, RAW])
    assert result["train_env_steps_per_s"] == 1e6 and result["rows"] == [TRAINED, RAW]
