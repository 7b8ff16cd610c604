"""Double jump: a 2-D robot jumps onto a step, then from it onto a higher platform.

The paper's simplification: the robot is limited to the sagittal plane (go1_planar.xml:
trunk x, z, pitch) and its left legs mirror the right ones (RobotSpec GO1_PLANAR), so the
policy's action and observation are the planar ones. The step and the platform are mocap
boxes (assets/scene_platforms.xml) whose heights mu raises (curricula/double_jump.py),
to 0.25 m and 0.50 m by default.

Reward terms, sign-free with signed weights below:
- `forward_velocity`: forward speed, capped (the paper's main term: get going);
- `joint_torque_l2`: small, against needless effort (the paper has no other terms; this
  one keeps the motion clean without steering it);
- early termination (the trunk touches anything, or tilts past 1 rad), fixed penalty.
Success: within the episode the robot stands on the platform: a foot has touched its top,
and the trunk is above it, upright and clear of it, for 0.5 s in a row.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjx_skills.curricula import double_jump as curriculum
from mjx_skills.posture import touching
from mjx_skills.rewards import forward_velocity, joint_torque_l2
from mjx_skills.robot import GO1_PLANAR, RobotState
from mjx_skills.task import CONTROL_DT, CurriculumSpec, Task, weighted_reward

EPISODE_LENGTH = 400  # 4 s: the run-up, two jumps and time to settle on the platform
STEP_X, STEP_HALF = 1.6, (0.4, 1.0, 0.5)  # scene_platforms.xml: front face at 1.2 m
PLATFORM_X, PLATFORM_HALF = 7.0, (5.0, 1.0, 0.5)  # front face at 2.0 m, 10 m long
MAX_SPEED = 2.5  # m/s
MAX_TILT = 1.0  # rad
STAND_CLEARANCE = 0.15  # m: the trunk's centre above the platform's top when standing
HOLD_STEPS = 50  # 0.5 s standing on the platform
TERMINATION_PENALTY = 5.0

ROBOT_GEOMS = GO1_PLANAR.collision_geoms  # trunk, 4 feet, 4 calves
CONTACT_PAIRS = (
    *GO1_PLANAR.pairs_with("step"),
    *GO1_PLANAR.pairs_with("platform"),
    "trunk_floor",
)
TRUNK_PAIRS = [0, len(ROBOT_GEOMS), 2 * len(ROBOT_GEOMS)]  # trunk on step, platform, floor
FEET_ON_PLATFORM = slice(len(ROBOT_GEOMS) + 1, len(ROBOT_GEOMS) + 5)

WEIGHTS = {"forward_velocity": 1.0, "joint_torque_l2": -1e-4}
# R_bar: running the 4 s near the 2.5 m/s cap earns ~10; a robot stopped by the step
# (before it, after ~0.5 s of run-up) earns ~1, one stopped by the platform ~2.5. 6.0 asks
# for both jumps in most episodes before the boxes grow; a step of 0.04 raises them by
# 8 mm and 16 mm, a small change to a jump that already clears the last heights. The GPU's
# 8192 envs run in step, so the rule decides once per ~40-iteration episode cycle: at 0.02
# mu reached 0.24 in 13 min with 50-90 % of each cycle on the platform; at 0.04 it reached
# 1 at iteration 1088 and best/ succeeds in 93.6 % at mu = 1 (H100, shared; skills.json).
THRESHOLD = 6.0
STEP = 0.04
# Joint-target reach, rad per unit of action (the default is 0.5). CPU, 128 envs, lr 1e-3,
# seed 0: mu 0.46 at 30 min with 0.8 against 0.18 with 0.5 (mu 0.74 at 70 min); seed 1
# stood still in both for 21 min (benchmarks/results/action_scale_cpu.json).
ACTION_SCALE = 0.8


@struct.dataclass
class Params:
    step_height: jax.Array  # m
    platform_height: jax.Array  # m
    termination_penalty: jax.Array


@struct.dataclass
class Memory:
    feet_on_platform: jax.Array  # a foot has touched the platform's top (bool)
    standing_steps: jax.Array  # int32, consecutive steps standing on the platform
    stood: jax.Array  # HOLD_STEPS reached (bool)
    max_x: jax.Array  # the trunk's furthest forward position (m)


def place_boxes(p: Params) -> tuple[jax.Array, jax.Array]:
    """Mocap poses of the step and the platform, their tops at the heights."""
    pos = jnp.stack(
        [
            jnp.stack([STEP_X, 0.0, p.step_height - STEP_HALF[2]]),
            jnp.stack([PLATFORM_X, 0.0, p.platform_height - PLATFORM_HALF[2]]),
        ]
    )
    return pos, jnp.tile(jnp.asarray([1.0, 0.0, 0.0, 0.0]), (2, 1))


def reward(robot: RobotState, action: jax.Array, last_action: jax.Array, p: Params, m: Memory):
    terms = {
        "forward_velocity": forward_velocity(robot, MAX_SPEED),
        "joint_torque_l2": joint_torque_l2(robot),
    }
    return weighted_reward(terms, WEIGHTS, CONTROL_DT)


def terminated(robot: RobotState, p: Params) -> jax.Array:
    trunk_hit = touching(robot.contacts, jnp.asarray(TRUNK_PAIRS))
    tilted = -robot.gravity[2] < jnp.cos(MAX_TILT)
    return trunk_hit | tilted


def standing_on_platform(robot: RobotState, p: Params) -> jax.Array:
    """Trunk over the platform (past its front face), upright, and high above its top."""
    over = robot.trunk_pos[0] - GO1_PLANAR.trunk_half_sizes[0] > PLATFORM_X - PLATFORM_HALF[0]
    upright = -robot.gravity[2] > 0.9
    return over & upright & (robot.trunk_pos[2] > p.platform_height + STAND_CLEARANCE)


def init_memory() -> Memory:
    no = jnp.zeros((), bool)
    return Memory(
        feet_on_platform=no,
        standing_steps=jnp.zeros((), jnp.int32),
        stood=no,
        max_x=jnp.zeros(()),
    )


def update_memory(m: Memory, robot: RobotState, p: Params) -> Memory:
    feet = m.feet_on_platform | touching(robot.contacts, FEET_ON_PLATFORM)
    standing = jnp.where(feet & standing_on_platform(robot, p), m.standing_steps + 1, 0)
    return Memory(
        feet_on_platform=feet,
        standing_steps=standing,
        stood=m.stood | (standing >= HOLD_STEPS),
        max_x=jnp.maximum(m.max_x, robot.trunk_pos[0]),
    )


def success(m: Memory, robot: RobotState, p: Params, terminated: jax.Array) -> jax.Array:
    return (~terminated) & m.stood


def make(step_height: float = 0.25, platform_height: float = 0.50) -> Task:
    """The task with the step's and the platform's target heights (m, at mu = 1)."""
    top = 2 * STEP_HALF[2]
    if not 0.0 < step_height < platform_height <= top:
        raise ValueError(
            f"heights must satisfy 0 < step_height < platform_height <= {top:g} m, got "
            f"{step_height} and {platform_height}"
        )

    def params(mu: jax.Array) -> Params:
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        return Params(
            step_height=f32(curriculum.step_height(mu, step_height)),
            platform_height=f32(curriculum.platform_height(mu, platform_height)),
            termination_penalty=f32(TERMINATION_PENALTY),
        )

    return Task(
        name="double_jump",
        description=f"2-D: jump onto a {step_height:g} m step, then onto a "
        f"{platform_height:g} m platform.",
        scene="scene_platforms.xml",
        episode_length=EPISODE_LENGTH,
        curriculum=CurriculumSpec(
            kind="environment-driven",
            quantity="platform height",
            unit="m",
            threshold=THRESHOLD,
            step=STEP,
            value=lambda mu: curriculum.platform_height(mu, platform_height),
            also={"step_height_m": lambda mu: curriculum.step_height(mu, step_height)},
        ),
        params=params,
        reward=reward,
        terminated=terminated,
        init_memory=init_memory,
        update_memory=update_memory,
        success=success,
        command=lambda p: jnp.stack([p.step_height, p.platform_height]),
        episode_stats=lambda m: {
            "reached_platform": m.feet_on_platform.astype(jnp.float32),
            "max_x": m.max_x,
        },
        contact_pairs=CONTACT_PAIRS,
        place_mocap=place_boxes,
        robot=GO1_PLANAR,
        action_scale=ACTION_SCALE,
    )


TASK = make()
