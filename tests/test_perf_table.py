"""benchmarks/perf_table.py: the README's table holds exactly the grid's rows (raw-only and
failed ones included) and the peer's line, and bad input gets one line and exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

from bench_scripts import BENCHMARKS, benchmark_script

perf_table = benchmark_script("perf_table")
SCRIPT = BENCHMARKS / "perf_table.py"

TRAINED = {
    "task": "running_jump",
    "scene": "scene_obstacle.xml",
    "impl": "jax",
    "num_envs": 8192,
    "train_env_steps_per_s": 697944,
    "train_physics_steps_per_s": 2791778,
    "raw_physics_steps_per_s": 4076269,
    "ratio": 0.685,
    "compile_s": 9.5,
    "peak_mem_bytes_per_env": 67182,
}
RAW_ONLY = {"task": "wall_backflip", "scene": "scene_wall.xml", "impl": "jax", "num_envs": 4096}
RESULT = {
    "device": "NVIDIA H100 80GB HBM3",
    "command": "python benchmarks/throughput.py --grid",
    "date": "2026-12-17",
    "task": "running_jump",
    "num_envs": 8192,
    "train_physics_steps_per_s": 2791778,
    "rows": [
        RAW_ONLY | {"raw_physics_steps_per_s": 5_000_000},
        TRAINED,
        {"task": "backflip", "impl": "jax", "num_envs": 32768, "error": "RESOURCE_EXHAUSTED"},
    ],
}


def test_a_trained_row_shows_its_numbers_in_millions():
    assert perf_table.table_row(TRAINED) == (
        "| running_jump (obstacle) | jax | 8192 | 1 | 0.70 M | 2.79 M | 4.08 M | 0.69 | 9.5 | 67 |"
    )
    unrolled = perf_table.table_row(TRAINED | {"gae_unroll": 20})
    assert unrolled.startswith("| running_jump (obstacle) | jax | 8192 | 20 | 0.70 M |")


def test_the_table_has_one_row_per_grid_row_sorted_and_the_peer_line():
    peer = {
        "peer_playground_env": "Go1JoystickFlatTerrain",
        "peer_num_envs": 8192,
        "peer_playground_physics_steps_per_s": 1_450_000,
        "speedup_vs_peer": 1.93,
    }
    lines = perf_table.table(RESULT | peer).splitlines()
    rows = [x for x in lines if x.startswith("| ")][2:]  # after the header and its rule
    assert [r.split(" | ")[0] for r in rows] == [
        "| backflip",
        "| running_jump (obstacle)",
        "| wall_backflip (wall)",
    ]
    assert "failed: RESOURCE_EXHAUSTED" in rows[0]
    assert rows[2] == "| wall_backflip (wall) | jax | 4096 | - | - | - | 5.00 M | - | - | - |"
    assert lines[-1].endswith(
        "1.45 M physics steps/s; ours (running_jump, 8192 envs) 2.79 M, **1.93x** (target >= 1.5)."
    )


def test_bad_input_gets_one_line_and_exit_2(tmp_path):
    no_grid = tmp_path / "throughput.json"
    no_grid.write_text(json.dumps({"device": "x"}))
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text("{")
    for args in ([], [str(tmp_path / "missing.json")], [str(no_grid)], [str(corrupt)]):
        done = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)
        assert done.returncode == 2, args
        assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
