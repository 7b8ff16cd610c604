"""Running jump's environment-driven curriculum: mu sets the obstacle's height.

At mu = 0 the obstacle's top is below the floor (there is no obstacle: the policy learns
to run); at mu = 1 it stands at the target height. Linear between, so each curriculum
step raises it by the same amount.
"""

from __future__ import annotations

import jax

START_HEIGHT = -0.05  # m: the top 5 cm below the floor, out of reach of the feet


def obstacle_height(mu: jax.Array, target: float = 0.40) -> jax.Array:
    """Height of the obstacle's top above the floor (m) at curriculum value mu."""
    return START_HEIGHT + mu * (target - START_HEIGHT)


def mu_at_floor(target: float = 0.40) -> float:
    """The curriculum value at which the obstacle's top reaches the floor."""
    return -START_HEIGHT / (target - START_HEIGHT)
