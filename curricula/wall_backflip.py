"""Wall backflip's curriculum: mu first stands the wall up, then takes the help away.

Two things make the task hard, and the curriculum changes one at a time: over the first
half of mu the wall rises from an incline (45 deg, a ramp the robot can run up) to
vertical, with the full assistive force; over the second half the wall stays vertical
and the assistive force fades to zero, so at mu = 1 the robot flips off the wall alone.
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
