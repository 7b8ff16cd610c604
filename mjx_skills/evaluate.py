"""Evaluate a saved run: many episodes of its deterministic policy at one mu.

The skill results (benchmarks/results/skills.json) come from here: 1000 episodes at
mu = 1, from the run's newest readable checkpoint (or, `best`, its best one), written to
`eval.json` (`eval_best.json`) in the run dir. `stochastic` samples the actions instead,
as training does, into `eval_stochastic.json` (`eval_best_stochastic.json`).
"""

from __future__ import annotations

import json
import pathlib

import jax
import jax.numpy as jnp

from mjx_skills import checkpoint, ppo
from mjx_skills.config import override
from mjx_skills.env import warp_installed
from mjx_skills.train import Run, load_run_config

EVAL_FILE = "eval.json"
BEST_EVAL_FILE = "eval_best.json"


def eval_path(run_dir: pathlib.Path, best: bool = False, stochastic: bool = False) -> pathlib.Path:
    """Where `evaluate_run` writes its result for the newest (or the best) checkpoint."""
    name = BEST_EVAL_FILE if best else EVAL_FILE
    if stochastic:
        name = name.replace(".json", "_stochastic.json")
    return pathlib.Path(run_dir) / name


def load_run(run_dir: pathlib.Path, best: bool = False) -> tuple[Run, ppo.TrainState, int]:
    """The run's config, its newest readable checkpoint (`best`: the best one) on one
    device, and its step."""
    run_dir = pathlib.Path(run_dir)
    config = load_run_config(run_dir)
    if config.env.impl == "warp" and not warp_installed():
        # The same physics on MJX's JAX path: a policy does not depend on the impl, so a
        # run trained with warp on a GPU evaluates and renders anywhere.
        config = override(config, **{"env.impl": "jax"})
    run = Run.build(config, devices=jax.local_devices()[:1], task_defaults=False)  # as trained
    folder = checkpoint.BEST_DIR if best else checkpoint.CHECKPOINT_DIR
    restored = checkpoint.restore_latest(run_dir, run.initial_state(), folder=folder)
    return run, restored.state, restored.step


def evaluate_run(
    run_dir: pathlib.Path,
    mu: float = 1.0,
    episodes: int = 1000,
    seed: int = 0,
    write: bool = True,
    best: bool = False,
    stochastic: bool = False,
) -> dict:
    """Success rate, mean return and length (and the task's episode numbers) over
    `episodes` episodes at `mu` of the newest (`best`: the best) checkpoint, acting on the
    policy's mode (`stochastic`: on sampled actions); also written to `eval_path` when
    `write`."""
    if not 0.0 <= mu <= 1.0:
        raise ValueError(f"mu must be in [0, 1], got {mu}")
    run, state, step = load_run(run_dir, best)
    evaluate = ppo.make_evaluator(run.env, run.networks, episodes, deterministic=not stochastic)
    metrics = evaluate(state.params, state.normalizer, jnp.float32(mu), jax.random.PRNGKey(seed))
    spec = run.env.task.curriculum
    result = {
        "task": run.config.task,
        "task_options": dict(run.config.task_options),
        "checkpoint": step,
        "best": best,
        "policy": "stochastic" if stochastic else "deterministic",
        "env_steps": step * run.config.ppo.env_steps_per_iteration,
        "mu": mu,
        "curriculum_value": float(spec.value(jnp.float32(mu))),
        "curriculum_unit": spec.unit,
        "episodes": episodes,
        "seed": seed,
        **{k: float(v) for k, v in jax.device_get(metrics).items()},
    }
    if write:
        eval_path(run_dir, best, stochastic).write_text(json.dumps(result, indent=2) + "\n")
    return result
