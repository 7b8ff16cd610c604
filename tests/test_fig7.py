"""benchmarks/fig7.py's table of the running jump's first stage: the env steps each run
took to raise the obstacle's top to the floor (the paper's third Fig. 7 finding)."""

from __future__ import annotations

import json

from bench_scripts import benchmark_script

from mjx_skills.config import PRESETS, override
from mjx_skills.curricula.running_jump import obstacle_height as height

fig7 = benchmark_script("fig7")


def fake_run(path, mus, obstacle_height=0.40):
    """A run dir with a running jump config and one metrics row per mu, 1000 steps apart,
    each with the obstacle's height there as its curriculum value (as training logs it)."""
    path.mkdir(parents=True)
    options = (("obstacle_height", obstacle_height),)
    config = override(PRESETS["tiny"], task="running_jump", task_options=options)
    (path / "config.json").write_text(json.dumps(config.to_dict()))
    rows = [
        {
            "iteration": i,
            "env_steps": 1000 * i,
            "mu": m,
            "curriculum_value": height(m, obstacle_height),
        }
        for i, m in enumerate(mus)
    ]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_first_stage_ends_where_the_obstacle_reaches_the_floor(tmp_path):
    # 0.40 m: the top reaches the floor at mu 0.05 / 0.45 = 0.111; at 0.20 m, at 0.2
    a = fake_run(tmp_path / "sw" / "fo-sn-seed0", [0.0, 0.02, 0.1, 0.12, 0.2])
    b = fake_run(tmp_path / "sw" / "fo-sn-seed1", [0.0, 0.04, 0.08])  # never got there
    c = fake_run(tmp_path / "sw" / "ro-sn-seed0", [0.0, 0.12, 0.2], obstacle_height=0.2)
    table = {
        "fo-sn": {"runs": {"sw/fo-sn-seed0": {}, "sw/fo-sn-seed1": {}}},
        "ro-sn": {"runs": {"sw/ro-sn-seed0": {}}},
    }
    fig7.add_first_stage(table, [a, b, c], "running_jump")
    fo, ro = table["fo-sn"], table["ro-sn"]
    assert fo["runs"]["sw/fo-sn-seed0"]["steps_to_obstacle"] == 3000
    assert fo["runs"]["sw/fo-sn-seed1"]["steps_to_obstacle"] is None
    assert (fo["mean_steps_to_obstacle"], fo["reached_obstacle"]) == (3000, "1/2")
    assert ro["runs"]["sw/ro-sn-seed0"]["steps_to_obstacle"] == 2000
    assert (ro["mean_steps_to_obstacle"], ro["reached_obstacle"]) == (2000, "1/1")


def test_other_tasks_get_no_first_stage_column(tmp_path):
    table = {"fo-sn": {"runs": {}}}
    fig7.add_first_stage(table, [], "backflip")
    assert table == {"fo-sn": {"runs": {}}}
