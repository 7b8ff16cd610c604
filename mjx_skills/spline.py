"""Clamped cubic splines through knots whose heights change inside jit.

A guiding trajectory (trunk height over forward position) has fixed knot positions but
knot heights that follow the curriculum (an obstacle's height). The spline's second
derivatives are linear in the knot heights, so the tridiagonal solve is done once, in
numpy, for the knot positions: evaluating is then a small matrix product and a lookup.
The ends are clamped to zero slope, so the spline joins the flat ground beyond its knots
with a continuous slope.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class ClampedSpline:
    """Knot positions `x` (strictly increasing) and the map from knot heights to the
    spline's second derivatives at the knots."""

    x: np.ndarray  # [n]
    curvature: np.ndarray  # [n, n]: second derivatives = curvature @ heights

    @classmethod
    def through(cls, x) -> ClampedSpline:
        x = np.asarray(x, np.float64)
        if x.ndim != 1 or len(x) < 2 or not np.all(np.diff(x) > 0):
            raise ValueError(f"spline knots must be >= 2 increasing positions, got {x}")
        n, h = len(x), np.diff(x)
        a, b = np.zeros((n, n)), np.zeros((n, n))
        # end rows: slope 0 at both ends
        a[0, :2] = 2 * h[0], h[0]
        b[0, :2] = -6 / h[0], 6 / h[0]
        a[-1, -2:] = h[-1], 2 * h[-1]
        b[-1, -2:] = 6 / h[-1], -6 / h[-1]
        for i in range(1, n - 1):  # continuity of the slope at interior knots
            a[i, i - 1 : i + 2] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
            b[i, i - 1 : i + 2] = 6 / h[i - 1], -6 / h[i - 1] - 6 / h[i], 6 / h[i]
        return cls(x=x.astype(np.float32), curvature=np.linalg.solve(a, b).astype(np.float32))

    def __call__(self, heights: jax.Array, at: jax.Array) -> jax.Array:
        """The spline through (x, heights) evaluated at `at` (flat beyond the end knots)."""
        x = jnp.asarray(self.x)
        m = jnp.asarray(self.curvature) @ heights
        at = jnp.clip(at, x[0], x[-1])
        i = jnp.clip(jnp.searchsorted(x, at, side="right") - 1, 0, len(self.x) - 2)
        x0, x1, z0, z1, m0, m1 = x[i], x[i + 1], heights[i], heights[i + 1], m[i], m[i + 1]
        h = x1 - x0
        left, right = x1 - at, at - x0
        return (
            (m0 * left**3 + m1 * right**3) / (6 * h)
            + (z0 / h - m0 * h / 6) * left
            + (z1 / h - m1 * h / 6) * right
        )
