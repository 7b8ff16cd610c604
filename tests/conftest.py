"""Shared fixtures: one locomotion env and its jitted, batched reset/step (compiled once).

The persistent compilation cache is pointed at <repo>/.jax_cache (git-ignored) before jax
is imported, so a second test run reuses the compiled env step (~20 s -> ~4 s on 2 cores).
Set JAX_COMPILATION_CACHE_DIR yourself to move or disable it. XLA_FLAGS gets the fast-compile
flags below added.
"""

import os
from pathlib import Path

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).parents[1] / ".jax_cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# The tests compile far more than they run (a few iterations of each of dozens of configs),
# so XLA's CPU backend optimises less: at level 1 (of 3) a PPO iteration's test took 68 s
# cold against 104, and a 300-iteration training fixture 94 s against 113; level 0
# compiled faster still but ran that fixture 4x slower. Set in the environment, so the
# CLI processes the tests spawn compile alike.
FAST_COMPILE = "--xla_backend_optimization_level=1"
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {FAST_COMPILE}".strip()

import jax  # noqa: E402
import pytest  # noqa: E402

from mjx_skills.config import PRESETS, TrainConfig, override  # noqa: E402
from mjx_skills.env import Env, EnvConfig  # noqa: E402
from mjx_skills.tasks import get_task  # noqa: E402
from mjx_skills.train import Run  # noqa: E402

TINY_ITERATIONS = 6  # the `cfg` fixture's run length


@pytest.fixture(scope="session")
def locomotion_env() -> Env:
    return Env(get_task("locomotion"), EnvConfig())


@pytest.fixture(scope="session")
def env_reset(locomotion_env):
    """jit(env.reset_batch): (keys [n], mu [n]) -> EnvState batch."""
    return jax.jit(locomotion_env.reset_batch)


@pytest.fixture(scope="session")
def env_step(locomotion_env):
    """jit(env.step_batch): (state batch, action [n, 12], mu [n]) -> (state, StepOutput).

    Compiled once per batch size; keep the batch size (and float32 mu) fixed to reuse it.
    """
    return jax.jit(locomotion_env.step_batch)


@pytest.fixture(scope="session")
def cfg() -> TrainConfig:
    """The tiny preset (16 envs, unroll 16, 2 minibatches, 2 epochs, 4 eval envs) for
    6 iterations, a checkpoint every 2, evaluation only at the end. Session-wide: the test
    files that train it on one worker share its compiled iteration (`Run.build`'s cache)."""
    base = PRESETS["tiny"]
    assert (base.ppo.num_envs, base.ppo.unroll_length, base.eval_envs) == (16, 16, 4)
    return override(
        base,
        total_steps=TINY_ITERATIONS * base.ppo.env_steps_per_iteration,
        eval_every=0,
        checkpoint_every=2,
    )


@pytest.fixture(scope="session")
def template(cfg: TrainConfig):
    """The initial training state of `cfg` (seed 0): a restore template and a start."""
    return Run.build(cfg).initial_state()
