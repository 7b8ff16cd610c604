"""Reward terms more than one task uses: sign-free kernels named <quantity>_<kernel>.

Tasks give them signed weights; `mjx_skills.task.weighted_reward` sums them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_skills.robot import RobotState


def forward_velocity(robot: RobotState, cap: float) -> jax.Array:
    """The trunk's forward speed, clipped to [-cap, cap]: faster earns no more, and one
    env whose physics runs away backwards cannot swamp a batch's value targets."""
    return jnp.clip(robot.trunk_lin_vel[0], -cap, cap)


def joint_torque_l2(robot: RobotState) -> jax.Array:
    return jnp.sum(jnp.square(robot.joint_torque))


def action_rate_l2(action: jax.Array, last_action: jax.Array) -> jax.Array:
    return jnp.sum(jnp.square(action - last_action))


def orientation_l2(robot: RobotState) -> jax.Array:
    """Squared horizontal part of gravity in the trunk frame: 0 when level."""
    return jnp.sum(jnp.square(robot.gravity[:2]))
