"""Double jump's environment-driven curriculum: mu raises the step and the platform.

Both grow linearly from low (a kerb and a low box: a run with two hops) to the target
heights, keeping their ratio, so the two jumps get harder together.
"""

from __future__ import annotations

import jax

START = (0.05, 0.10)  # m: step and platform heights at mu = 0


def step_height(mu: jax.Array, target: float = 0.25) -> jax.Array:
    """Height of the first step's top above the floor (m)."""
    return START[0] + mu * (target - START[0])


def platform_height(mu: jax.Array, target: float = 0.50) -> jax.Array:
    """Height of the high platform's top above the floor (m)."""
    return START[1] + mu * (target - START[1])
