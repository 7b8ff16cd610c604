"""Locomotion's task-driven curriculum: mu sets the target running speed."""

from __future__ import annotations

import jax


def target_speed(mu: jax.Array, v_min: float = 0.5, v_max: float = 2.5) -> jax.Array:
    """Target forward speed in m/s: v_min at mu = 0, v_max at mu = 1, linear between."""
    return v_min + mu * (v_max - v_min)
