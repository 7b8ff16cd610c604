"""How the trunk sits: clearance above the floor and "on its feet", shared by the tasks
whose success is a landing (flips, jumps)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from mjx_skills.robot import GO1, RobotState


def trunk_clearance(robot: RobotState) -> jax.Array:
    """Height of the trunk box's lowest corner above the floor (m)."""
    w, x, y, z = robot.trunk_quat
    # world-z components of the trunk's body axes (third row of the rotation matrix)
    rz = jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    return robot.trunk_pos[2] - jnp.sum(jnp.abs(rz) * jnp.asarray(GO1.trunk_half_sizes))


def heading(robot: RobotState) -> jax.Array:
    """Yaw of the trunk's forward axis over the floor (rad, in (-pi, pi]; 0 at the start,
    which faces +x). Meaningful while the trunk is not near vertical: read it landed."""
    w, x, y, z = robot.trunk_quat
    return jnp.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def touching(contacts: jax.Array, which=slice(None)) -> jax.Array:
    """Whether any of the task's contact pairs `which` (indices or a slice into
    `RobotState.contacts`) touched in the control step. False when there are none."""
    return jnp.any(contacts[which] > 0.0)


def uprightness(robot: RobotState, half_at_deg: float = 20.0) -> jax.Array:
    """1 with the trunk level, 1/2 at `half_at_deg` of tilt, 0.07 at twice that, ~0 on its
    side or back: a landing reward with a slope, where `on_feet` is all or nothing. (Of
    1 - cos(tilt), not of the gravity's x-y part, which is as small upside down.)"""
    lean = 1.0 + robot.gravity[2]  # 1 - cos(tilt): 0 level, 2 upside down
    return jnp.exp2(-lean / (1.0 - math.cos(math.radians(half_at_deg))))


def on_feet(robot: RobotState, min_up: float = 0.9, min_clearance: float = 0.05) -> jax.Array:
    """Upright (trunk z axis near world up) with the trunk well clear of the ground."""
    return (-robot.gravity[2] > min_up) & (trunk_clearance(robot) > min_clearance)
