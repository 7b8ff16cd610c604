"""benchmarks/probe_summary.py: the advances, episode-weighted means, per-step reward terms
and touches per height that skills_cpu_probes.json quotes, on hand-built metrics rows of an
obstacle task and of a flip; bad input gets exit 2."""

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
BY_PART = [  # row 6 is the newer log, with the touching part; row 5 an older one without
    row(5, 0.2, 0.02, 10, 0.5),
    row(6, 0.2, 0.02, 30, 0.5, **{"episode/touched_by_hind_legs": 0.4}),
]


def test_advances_name_iteration_minutes_and_height():
    assert probe_summary.advances(ROWS) == [[3, 3.0, 0.01]]


def test_means_weigh_rows_by_their_episodes():
    assert probe_summary.weighted(ROWS[:2], "episode/touched_obstacle") == 0.3  # (0*10+0.4*30)/40
    assert probe_summary.weighted(ROWS[2:3], "episode_return") is None


def test_touches_are_read_per_height():
    by_height = probe_summary.at_each_value(ROWS)
    assert [h["curriculum_value"] for h in by_height] == [-0.05, 0.01]
    assert by_height[0]["training_touched"] == 0.3
    assert by_height[1]["training_touched"] == 0.6  # the empty row 3 does not count
    assert by_height[1]["eval_mode_touched_range"] == [1.0, 1.0]
    assert "training_touched_by_hind_legs" not in by_height[1]  # not logged there
    (part,) = probe_summary.at_each_value(BY_PART)
    assert part["training_touched_by_hind_legs"] == 0.4  # of the rows that log it


def test_the_return_of_a_touched_and_an_untouched_episode_is_read_off_a_line():
    # returns on the line 6 - 5 x touched, and a below-floor row off it that must not count
    rows = [row(i, 0.1, 0.02, 10, t, episode_return=6.0 - 5.0 * t) for i, t in ((1, 0.2), (2, 0.6))]
    rows.append(row(3, 0.0, -0.01, 10, 0.0, episode_return=-50.0))
    assert probe_summary.return_against_touched(rows) == {
        "iterations": 2,
        "untouched": 6.0,
        "touched": 1.0,
    }
    assert probe_summary.return_against_touched(ROWS) is None  # one row above the floor


def test_a_flip_run_reads_its_own_episode_numbers_and_reward_terms():
    flip = [
        {
            "iteration": i,
            "wall_s": 60.0 * i,
            "mu": 0.0,
            "curriculum_value": 45.0,
            "episodes": n,
            "episode_return": 2.0,
            "success_rate": 0.0,
            "episode/max_rotation": rot,
            "episode/max_rotation_max": 9.0,  # a twin of the mean: left out
            "reward/pitch_rate": rate,
            "loss/policy_dist_max_loc": 1.5,
        }
        for i, n, rot, rate in ((1, 10, 2.0, 0.01), (2, 30, 4.0, 0.03))
    ]
    (part,) = probe_summary.summary(flip)["stretches"]
    assert part["episode/max_rotation"] == 3.5  # (2*10 + 4*30) / 40
    assert "episode/max_rotation_max" not in part
    assert part["reward_per_step"] == {"pitch_rate": 0.02}  # per iteration, not per episode
    (wall,) = probe_summary.at_each_value(flip)
    assert wall == {"curriculum_value": 45.0, "iterations": 2, "training_success": 0.0}
    assert probe_summary.return_against_touched(flip) is None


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
