"""benchmarks/merge_throughput.py: one card's measurement files become one throughput.json
whose rows are each (task, impl, envs) once, the latest measurement winning, and files
from different cards or bad input get one line and exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

from bench_scripts import BENCHMARKS, benchmark_script

merge_throughput = benchmark_script("merge_throughput")
SCRIPT = BENCHMARKS / "merge_throughput.py"
H100 = "NVIDIA H100 80GB HBM3"


def trained(task: str, envs: int, steps: float, impl: str = "jax") -> dict:
    return {"task": task, "impl": impl, "num_envs": envs, "train_env_steps_per_s": steps}


HEADLINE = {
    "device": H100,
    "date": "2026-12-25",
    "command": "python benchmarks/throughput.py --num-envs 32768",
    "speedup_vs_peer": 10.7,
    **trained("locomotion", 32768, 1.5e6),
}
OLD_GRID = {
    "device": H100,
    "date": "2026-12-23",
    **trained("locomotion", 8192, 0.9e6),
    "rows": [trained("locomotion", 32768, 1.4e6), trained("running_jump", 8192, 0.7e6)],
}
RAW = {
    "device": H100,
    "date": "2026-12-24",
    "raw_rows": [
        {"task": "running_jump", "impl": "jax", "num_envs": 8192, "raw_physics_steps_per_s": 4e6},
        {"task": "wall_backflip", "impl": "jax", "num_envs": 8192, "raw_physics_steps_per_s": 3e6},
    ],
}


def test_rows_are_unique_the_latest_wins_and_trained_rows_beat_raw_ones():
    result = merge_throughput.merge(
        HEADLINE, [("old.json", OLD_GRID), ("raw.json", RAW)], "new.json"
    )
    by_key = {merge_throughput.key(r): r for r in result["rows"]}
    assert len(by_key) == len(result["rows"]) == 4
    assert by_key["locomotion", "jax", 32768]["train_env_steps_per_s"] == 1.5e6  # headline
    assert by_key["locomotion", "jax", 32768]["source"] == "new.json"
    assert by_key["locomotion", "jax", 8192]["date"] == "2026-12-23"  # the old file's headline
    assert "train_env_steps_per_s" in by_key["running_jump", "jax", 8192]  # not the raw-only one
    assert by_key["wall_backflip", "jax", 8192]["source"] == "raw.json"
    assert result["speedup_vs_peer"] == 10.7 and result["date"] == "2026-12-25"
    assert result["sources"] == ["old.json", "raw.json", "new.json"]


def run(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True
    )


def test_the_script_writes_a_table_perf_table_reads(tmp_path):
    headline, grid, out = tmp_path / "h.json", tmp_path / "g.json", tmp_path / "t.json"
    headline.write_text(json.dumps(HEADLINE))
    grid.write_text(json.dumps(OLD_GRID))
    assert run(headline, grid, "--out", out).returncode == 0
    table = subprocess.run(
        [sys.executable, str(BENCHMARKS / "perf_table.py"), str(out)],
        capture_output=True,
        text=True,
    )
    assert table.returncode == 0
    assert table.stdout.count("| locomotion") == 2
    assert "Rows from `g.json`, `h.json`" in table.stdout


def test_mixed_cards_and_bad_input_get_one_line_and_exit_2(tmp_path):
    h100, h200 = tmp_path / "h100.json", tmp_path / "h200.json"
    h100.write_text(json.dumps(HEADLINE))
    h200.write_text(json.dumps(OLD_GRID | {"device": "NVIDIA H200"}))
    corrupt, no_row = tmp_path / "corrupt.json", tmp_path / "no_row.json"
    corrupt.write_text("{")
    no_row.write_text(json.dumps({"device": H100}))
    out = tmp_path / "out.json"
    for args in ([h100, h200], [corrupt], [no_row], [tmp_path / "missing.json"], [h100, corrupt]):
        done = run(*args, "--out", out)
        assert done.returncode == 2, args
        assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    assert not out.exists()


def test_the_headline_files_own_rows_are_kept():
    grid_headline = HEADLINE | {"rows": [trained("backflip", 4096, 0.5e6)]}
    result = merge_throughput.merge(grid_headline, [("old.json", OLD_GRID)], "new.json")
    by_key = {merge_throughput.key(r): r for r in result["rows"]}
    assert by_key["backflip", "jax", 4096]["source"] == "new.json"
    assert by_key["locomotion", "jax", 32768]["train_env_steps_per_s"] == 1.5e6
