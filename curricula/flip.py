"""Flips' task-driven curriculum (backflip, barrel roll): mu phases in the penalty for
ending an episode early (a fall, a landing on the back).

At mu = 0 there is no penalty, so the policy is free to learn the rotation; the task's
R_bar sits near the return of a full rotation, so mu only starts to grow once full flips
happen, and then the penalty grows with it until landing safely is what pays.
"""

from __future__ import annotations

import jax


def termination_penalty(mu: jax.Array, maximum: float = 10.0) -> jax.Array:
    """Penalty for early termination: 0 at mu = 0, `maximum` at mu = 1, linear between."""
    return mu * maximum
