"""Wall backflip's curriculum: mu first stands the wall up, then takes the help away.

Two things make the task hard, and the curriculum changes one at a time: over the first
half of mu the wall rises from an incline (45 deg, a ramp the robot can run up) to
vertical, with the full assistive force; over the second half the wall stays vertical
and the assistive force fades to zero, so at mu = 1 the robot flips off the wall alone.
Optionally (`penalty_ramp` > 0) a first stretch of mu phases in the penalty for ending an
episode early, at the easiest wall with full help, as the flips' curriculum does
(curricula/flip.py); the wall and the help then follow the rest of mu.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def wall_angle(mu: jax.Array, start: float = 45.0, end: float = 90.0) -> jax.Array:
    """The wall's angle from the floor in degrees."""
    return start + jnp.minimum(1.0, 2.0 * mu) * (end - start)


def assist_scale(mu: jax.Array) -> jax.Array:
    """Share of the full assistive force: 1 up to mu = 0.5, then down to 0 at mu = 1."""
    return jnp.clip(2.0 - 2.0 * mu, 0.0, 1.0)


def stage(mu: jax.Array, penalty_ramp: float = 0.0) -> jax.Array:
    """The share of mu's span past the penalty ramp, in [0, 1]: what the wall and the help
    follow (mu itself when there is no ramp)."""
    return jnp.clip((mu - penalty_ramp) / (1.0 - penalty_ramp), 0.0, 1.0)


def penalty_scale(mu: jax.Array, penalty_ramp: float = 0.0) -> jax.Array:
    """Share of the full termination penalty: 0 at mu = 0 up to 1 at mu = penalty_ramp, 1
    throughout when there is no ramp."""
    if penalty_ramp == 0.0:
        return jnp.ones_like(mu)
    return jnp.clip(mu / penalty_ramp, 0.0, 1.0)
