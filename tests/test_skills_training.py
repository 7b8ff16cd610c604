"""Skill tasks through the whole trainer on the CPU: a few tiny iterations each, so
mocap placement, contact reading, the wall's assistive force and the mirrored 2-D robot
run inside the jitted PPO iteration and the evaluator, metrics.jsonl carries each
curriculum's values in task units, and a checkpoint with all of it resumes.

Two tasks cover those paths (each compile costs a minute on two cores; running_jump and
the flips step their envs under jit in their own test files).

(Whether a skill is *learned* is a GPU question: benchmarks/results/skills.json.)
"""

from __future__ import annotations

import math

import pytest

from mjx_skills import checkpoint, logs
from mjx_skills.config import PRESETS, override
from mjx_skills.train import train

ITERATIONS = 2

# task -> (metrics key of the curriculum value, its value at mu = 0, other logged keys)
EXPECT = {
    "wall_backflip": (
        "wall_angle",
        45.0,
        ["assist_force_N", "reward/pitch_rate", "episode/airborne_rotation", "eval/max_rotation"],
    ),
    "double_jump": ("platform_height", 0.10, ["step_height_m", "episode/reached_platform"]),
}


@pytest.mark.parametrize("task", sorted(EXPECT))
def test_a_skill_trains_and_logs_its_curriculum(task, tmp_path):
    base = PRESETS["tiny"]
    cfg = override(
        base,
        task=task,
        total_steps=ITERATIONS * base.ppo.env_steps_per_iteration,
        eval_every=0,
        checkpoint_every=ITERATIONS,
    )
    row = train(cfg, tmp_path, say=lambda _: None)
    key, at_zero, others = EXPECT[task]
    rows = logs.read_metrics(tmp_path)
    assert [r["iteration"] for r in rows] == list(range(1, ITERATIONS + 1))
    assert row[key] == pytest.approx(at_zero) and row["curriculum_value"] == row[key]
    for k in others:
        assert k in row, k
    assert math.isfinite(row["eval_mu1/return"]) and math.isfinite(row["step_reward"])
    assert row["step_reward_min"] <= row["step_reward"]  # the batch's worst step
    assert row["diverged"] == 0.0
    assert checkpoint.steps(tmp_path) == [ITERATIONS]
    if task != "wall_backflip":  # one resume (a recompile) is enough
        return
    # the checkpoint (with the mocap poses and contact flags in the env state) resumes
    more = override(cfg, total_steps=(ITERATIONS + 1) * base.ppo.env_steps_per_iteration)
    said = []
    row = train(more, tmp_path, resume=True, say=said.append)
    assert row["iteration"] == ITERATIONS + 1 and f"at iteration {ITERATIONS}" in said[0]
    assert checkpoint.steps(tmp_path)[-1] == ITERATIONS + 1
