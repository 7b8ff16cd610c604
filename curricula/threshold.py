"""The paper's threshold rule: mu grows by a step when the episodic return passes R_bar.

The state is a pytree carried in the training state, updated inside the jitted iteration
from the episodes that finished in it, and checkpointed with everything else. `mu` may be
a scalar (the paper) or one value per env: `advance` broadcasts either way.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class CurriculumState:
    mu: jax.Array  # task parameter in [0, 1]; () or [num_envs]
    step: jax.Array  # how much mu grows per advance
    threshold: jax.Array  # R_bar: mean episodic return that earns an advance
    advances: jax.Array  # int32, how many times mu has grown
    last_mean_return: jax.Array  # mean return of the episodes the last decision saw
    last_episodes: jax.Array  # how many episodes that was


def init(threshold: float, step: float, mu: float = 0.0) -> CurriculumState:
    if not 0.0 <= mu <= 1.0:
        raise ValueError(f"curriculum mu must be in [0, 1], got {mu}")
    if not step > 0.0:
        raise ValueError(f"curriculum step must be > 0, got {step}")
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return CurriculumState(
        mu=f32(mu),
        step=f32(step),
        threshold=f32(threshold),
        advances=jnp.zeros((), jnp.int32),
        last_mean_return=f32(jnp.nan),
        last_episodes=f32(0.0),
    )


def advance(state: CurriculumState, return_sum: jax.Array, episodes: jax.Array) -> CurriculumState:
    """Apply the threshold rule to the episodes that finished in this iteration.

    `return_sum` and `episodes` are totals over all devices (psum them first), so every
    device takes the same decision. With no finished episode nothing changes.
    """
    mean_return = return_sum / jnp.maximum(episodes, 1.0)
    passed = (episodes > 0) & (mean_return > state.threshold) & jnp.any(state.mu < 1.0)
    mu = jnp.where(passed, jnp.minimum(1.0, state.mu + state.step), state.mu)
    return state.replace(
        mu=mu,
        advances=state.advances + passed.astype(jnp.int32),
        last_mean_return=jnp.where(episodes > 0, mean_return, state.last_mean_return),
        last_episodes=jnp.asarray(episodes, jnp.float32),
    )
