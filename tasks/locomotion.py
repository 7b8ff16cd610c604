"""Locomotion: run forward at a target speed that the curriculum raises (task-driven).

The paper's basic locomotion task: mu maps to the target speed (curricula/locomotion.py),
0.5 m/s at mu = 0 up to 2.5 m/s at mu = 1. The policy sees the target speed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjx_skills.curricula import locomotion as curriculum
from mjx_skills.rewards import action_rate_l2, joint_torque_l2, orientation_l2
from mjx_skills.robot import RobotState
from mjx_skills.task import CONTROL_DT, CurriculumSpec, Task, weighted_reward

EPISODE_LENGTH = 500  # 5 s: long enough to reach and hold the target speed
SETTLE_STEPS = 100  # the first 1 s (accelerating) does not count towards success
SUCCESS_TOLERANCE = 0.3  # m/s, mean |v_x - target| over the rest of the episode
MIN_TRUNK_HEIGHT = 0.15  # m; below this the robot has fallen
MAX_TILT = 1.0  # rad between the trunk's up axis and the world's

# Signed weights of the sign-free terms below (Isaac Lab / Playground style).
WEIGHTS = {
    "forward_velocity_tracking": 1.0,
    "joint_torque_l2": -2e-4,
    "action_rate_l2": -0.01,
    "orientation_l2": -1.0,
}
TRACKING_SIGMA = 0.5  # m/s: width of the velocity-tracking kernel (legged_gym's 0.25 m^2/s^2)

# R_bar: a perfect episode earns ~5 (1 per second for 5 s, dt-scaled). 3.0 asks for good
# tracking over most of the episode at the current speed, net of the penalties, before the
# target rises; a step of 0.05 raises the target by 0.1 m/s, small enough that a policy
# tracking the old speed still earns most of the tracking reward at the new one.
THRESHOLD = 3.0
STEP = 0.05


@struct.dataclass
class Params:
    target_speed: jax.Array  # m/s
    termination_penalty: jax.Array


@struct.dataclass
class Memory:
    error_sum: jax.Array  # sum of |v_x - target| after SETTLE_STEPS
    steps: jax.Array


def params(mu: jax.Array) -> Params:
    return Params(
        target_speed=jnp.asarray(curriculum.target_speed(mu), jnp.float32),
        termination_penalty=jnp.asarray(2.0, jnp.float32),
    )


# Reward terms: sign-free kernels named <quantity>_<kernel>.
def forward_velocity_tracking(robot: RobotState, p: Params) -> jax.Array:
    return jnp.exp(-jnp.square(robot.trunk_lin_vel[0] - p.target_speed) / TRACKING_SIGMA**2)


def reward(robot: RobotState, action: jax.Array, last_action: jax.Array, p: Params, m: Memory):
    terms = {
        "forward_velocity_tracking": forward_velocity_tracking(robot, p),
        "joint_torque_l2": joint_torque_l2(robot),
        "action_rate_l2": action_rate_l2(action, last_action),
        "orientation_l2": orientation_l2(robot),
    }
    return weighted_reward(terms, WEIGHTS, CONTROL_DT)


def terminated(robot: RobotState, p: Params) -> jax.Array:
    fallen = robot.trunk_pos[2] < MIN_TRUNK_HEIGHT
    tilted = -robot.gravity[2] < jnp.cos(MAX_TILT)
    return fallen | tilted


def init_memory() -> Memory:
    return Memory(error_sum=jnp.zeros(()), steps=jnp.zeros((), jnp.int32))


def update_memory(m: Memory, robot: RobotState, p: Params) -> Memory:
    counted = m.steps >= SETTLE_STEPS
    error = jnp.abs(robot.trunk_lin_vel[0] - p.target_speed)
    return Memory(error_sum=m.error_sum + jnp.where(counted, error, 0.0), steps=m.steps + 1)


def success(m: Memory, robot: RobotState, p: Params, terminated: jax.Array) -> jax.Array:
    counted = jnp.maximum(m.steps - SETTLE_STEPS, 1)
    return (~terminated) & (m.steps > SETTLE_STEPS) & (m.error_sum / counted < SUCCESS_TOLERANCE)


def command(p: Params) -> jax.Array:
    return jnp.atleast_1d(p.target_speed)


TASK = Task(
    name="locomotion",
    description="Run forward at a target speed that the curriculum raises from 0.5 to 2.5 m/s.",
    scene="scene_flat.xml",
    episode_length=EPISODE_LENGTH,
    curriculum=CurriculumSpec(
        kind="task-driven",
        quantity="target speed",
        unit="m/s",
        threshold=THRESHOLD,
        step=STEP,
        value=curriculum.target_speed,
    ),
    params=params,
    reward=reward,
    terminated=terminated,
    init_memory=init_memory,
    update_memory=update_memory,
    success=success,
    command=command,
)
