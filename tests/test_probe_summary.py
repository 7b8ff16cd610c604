"""benchmarks/probe_summary.py: the advances, episode-weighted means and touches per height
that skills_cpu_probes.json quotes, on hand-built metrics rows; bad input gets exit 2."""

from __future__ import annotations

import gzip
import json
import subprocess
import sys

from bench_scripts import BENCHMARKS, benchmark_script

probe_summary = benchmark_script("probe_summary")
SCRIPT = BENCHMARKS / "probe_summary.py"


def row(iteration: int, mu: float, height: float, episodes: int, touched: float, **extra):
    return {
        "iteration": iteration,
        "wall_s": 60.0 * iteration,
        "mu": mu,
        "curriculum_value": height,
        "episodes": episodes,
        "episode_return": 1.0 * iteration,
        "success_rate": 0.5,
        "episode/touched_obstacle": touched,
        "reward/forward_velocity": 0.1,
        "loss/policy_dist_max_loc": 2.0,
        **extra,
    }


ROWS = [
    row(1, 0.0, -0.05, 10, 0.0),
    row(2, 0.0, -0.05, 30, 0.4, **{"eval/touched_obstacle": 0.25}),
    row(3, 0.1, 0.01, 0, 0.9),  # no finished episode: weighs nothing
    row(4, 0.1, 0.01, 20, 0.6, **{"eval/touched_obstacle": 1.0}),
]


def test_advances_name_iteration_minutes_and_height():
    assert probe_summary.advances(ROWS) == [[3, 3.0, 0.01]]


def test_means_weigh_rows_by_their_episodes():
    assert probe_summary.weighted(ROWS[:2], "episode/touched_obstacle") == 0.3  # (0*10+0.4*30)/40
    assert probe_summary.weighted(ROWS[2:3], "episode_return") is None


def test_touches_are_read_per_height():
    by_height = probe_summary.touched_at_each_height(ROWS)
    assert [h["height_m"] for h in by_height] == [-0.05, 0.01]
    assert by_height[0]["training_touched"] == 0.3
    assert by_height[1]["training_touched"] == 0.6  # the empty row 3 does not count
    assert by_height[1]["eval_mode_touched_range"] == [1.0, 1.0]


def test_reads_a_committed_gz_like_a_run_dir(tmp_path):
    gz = tmp_path / "m.jsonl.gz"
    with gzip.open(gz, "wt") as f:
        f.write("".join(json.dumps(r) + "\n" for r in ROWS))
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in ROWS))
    assert probe_summary.load(gz) == probe_summary.load(tmp_path / "run") == ROWS
    out = subprocess.run([sys.executable, str(SCRIPT), str(gz)], capture_output=True, text=True)
    assert out.returncode == 0 and json.loads(out.stdout)["advances"] == [[3, 3.0, 0.01]]


def test_missing_or_corrupt_input_gets_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.jsonl.gz"
    bad.write_bytes(b"not gzip")
    for path in (tmp_path / "absent", bad):
        out = subprocess.run(
            [sys.executable, str(SCRIPT), str(path)], capture_output=True, text=True
        )
        assert out.returncode == 2, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1 and "probe_summary.py" in out.stderr
