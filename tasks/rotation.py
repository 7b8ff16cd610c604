"""What backflip and barrel roll share: one full rotation of the trunk about a body axis,
then a landing on the feet (the paper's flips). Each task file picks the axis, direction
and weights; the curriculum (curricula/flip.py) phases in the termination penalty.

A flip is a turn in the air, not a tumble over the feet: the scene
(assets/scene_acrobatics.xml) makes the calves collide with the floor, and the task reads
the feet's and calves' floor contacts to tell flight from ground.

Reward terms (sign-free; weights in the task file):
- `rotation_rate`: the angular velocity about the flip axis in the flip direction, clipped
  at `max_rate`, paid only for new progress in the turn (rotation beyond the episode's
  furthest, up to the full turn): rocking back and forth, or spinning on after the
  turn, does not pay; at most 2 pi of it per episode;
  rotation with a foot or calf on the floor pays a share of it (`ground_share`, per
  task; the take-off and landing earn, but a tumble over the legs earns less than a
  flip);
- `off_axis_rate_l2`: squared angular velocity about the two axes that must stay still
  (roll and yaw for a backflip, pitch and yaw for a barrel roll), each rate clipped
  at `max_rate` like the reward's (yaw is among them since a CPU-trained barrel roll
  penalised for pitch alone landed with its heading turned by ~76 deg). Every term is
  bounded, so one env whose physics jitters at a huge (but finite) rate cannot swamp
  the value targets and, through advantage normalisation, the whole batch's gradient (the
  suspected cause of what the first GPU backflip showed: a policy turning full flips
  collapsed after its value loss jumped 10^4-fold while the mean reward terms stayed
  flat);
- `upright_after_turn`: once a flip is done (the full turn, `AIRBORNE_TURN` of it in
  flight, so a tumble that stands up earns none of it), how upright the trunk is (a
  kernel of the tilt, `posture.uprightness`: 1 level, 1/2 at 20 deg), paid every step:
  the landing the success detector asks for. With the termination penalty alone, the
  GPU-trained backflip learned to keep its trunk off the floor, not to stand: its turns
  overshot 2 pi by ~0.7 rad on average and none ended on its feet (0 % success);
- `joint_torque_l2`.
An episode ends when the trunk touches the ground (box-plane clearance from the trunk's
pose): a flip spun on the back cannot count. Success needs a full turn with at least
`AIRBORNE_TURN` of it in flight, then the feet: upright, the trunk clear of the ground,
for `hold_steps` in a row.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_skills.curricula import flip as curriculum
from mjx_skills.posture import heading, on_feet, touching, trunk_clearance, uprightness
from mjx_skills.rewards import joint_torque_l2
from mjx_skills.robot import GO1, RobotState
from mjx_skills.task import CONTROL_DT, CurriculumSpec, Task, weighted_reward

FULL_TURN = 2.0 * math.pi
AIRBORNE_TURN = math.pi  # a real flip turns most of its 2 pi in flight; a tumble, none of it
GROUND_SHARE = 0.5  # the default share of the rotation reward while a foot or calf is down
AXES = {"roll": 0, "pitch": 1, "yaw": 2}
FLOOR_PAIRS = tuple(f"{g}_floor" for g in (*GO1.feet, *GO1.calves))  # scene_acrobatics.xml


@struct.dataclass
class Params:
    termination_penalty: jax.Array


@struct.dataclass
class Memory:
    rotation: jax.Array  # accumulated rotation in the flip direction (rad)
    max_rotation: jax.Array  # the largest it has been this episode
    airborne_rotation: jax.Array  # the part of it turned with no foot or calf on the floor
    upright_steps: jax.Array  # consecutive steps on the feet after a full turn
    heading: jax.Array  # the trunk's latest yaw (rad): at the episode's end, how far it turned


def params(mu: jax.Array) -> Params:
    return Params(termination_penalty=jnp.asarray(curriculum.termination_penalty(mu), jnp.float32))


def on_ground(robot: RobotState) -> jax.Array:
    """A foot or a calf touches the floor (the task's contact pairs)."""
    return touching(robot.contacts)


def flight_weighted(
    rate: jax.Array, grounded: jax.Array, ground_share: float = GROUND_SHARE
) -> jax.Array:
    """The rotation reward's rate: full in the air, `ground_share` of it on the ground."""
    return rate * jnp.where(grounded, ground_share, 1.0)


def airborne_part(turned: jax.Array, grounded: jax.Array) -> jax.Array:
    """The part of a step's rotation that counts towards `AIRBORNE_TURN`."""
    return jnp.where(grounded, 0.0, turned)


def on_feet_after_turn(max_rotation: jax.Array, robot: RobotState) -> jax.Array:
    """On the feet once the full turn was reached (the episode's furthest rotation), not
    only while the running total is past it: a flip overshoots, then the landing pitches
    it back level, so the total settles just short of 2 pi (a CPU-trained backflip stood
    level for 1 s at 2 pi - 0.08 and counted 0/500 when the total was checked)."""
    return (max_rotation >= FULL_TURN) & on_feet(robot)


def flipped(m: Memory) -> jax.Array:
    """A full turn is done, enough of it in flight to be a flip."""
    return (m.max_rotation >= FULL_TURN) & (m.airborne_rotation >= AIRBORNE_TURN)


# The flips decide on each iteration's finished episodes (no window). Their R_bar 4.5 and
# step were chosen and measured that way, and that way the penalty for a bad landing ramps
# up on the survivors' iterations before most sampled landings hold: the CPU backflip and
# the H100 barrel roll reached mu = 1 and landed 97-100 % there (README). Pooling num_envs
# episodes asks that few sampled episodes fall at each penalty. A CPU backflip (seed 0, 128
# envs, lr 1e-3, step 0.3) then sat at mu 0.6 from iteration 1117 to 1801 (111 decisions,
# window means 1.0-4.0), though its mode had learned to land: its best checkpoint (1520) landed
# 96.6 % of 500 episodes at mu = 1. With the per-iteration rule, the same settings (commit
# 36f9798) reached mu = 1 at iteration 1134 (benchmarks/results/curriculum_window_cpu.json).
CURRICULUM_WINDOW = 0.0


def make_rotation_task(
    name: str,
    description: str,
    axis: str,
    direction: float,
    weights: dict[str, float],
    threshold: float,
    step: float,
    # 2 s: a crouch, ~0.6 s of flight, the landing and `hold_steps` on the feet. 1.5 s left
    # little room: the GPU-trained backflip turned at ~4.3 rad/s on average over all 150
    # steps, so its full turn came late
    episode_length: int = 200,
    max_rate: float = 15.0,
    hold_steps: int = 50,
    action_scale: float = 0.5,
    ground_share: float = GROUND_SHARE,
) -> Task:
    """A task: one full turn about `axis` (body frame) in `direction` (+1/-1), landed."""
    spin = AXES[axis]
    still = np.asarray([i for i in AXES.values() if i != spin])  # the two off-axis rates

    def turned(robot: RobotState) -> jax.Array:
        """This control step's rotation in the flip direction (rad)."""
        return direction * robot.trunk_ang_vel[spin] * CONTROL_DT

    def rotation_rate(robot: RobotState, m: Memory) -> jax.Array:
        # progress only: the part of this step's turn beyond the episode's furthest so far
        # (up to the full turn), as a rate. Paying every forward swing let a CPU-trained
        # barrel roll rock from side to side past R_bar without ever turning 1 rad.
        reached = jnp.minimum(m.rotation + turned(robot), FULL_TURN)
        rate = jnp.clip((reached - m.max_rotation) / CONTROL_DT, 0.0, max_rate)
        return flight_weighted(rate, on_ground(robot), ground_share)

    def off_axis_rate_l2(robot: RobotState) -> jax.Array:
        return jnp.sum(jnp.square(jnp.clip(robot.trunk_ang_vel[still], -max_rate, max_rate)))

    def upright_after_turn(robot: RobotState, m: Memory) -> jax.Array:
        return jnp.where(flipped(m), uprightness(robot), 0.0)

    def reward(robot, action, last_action, p, m):
        terms = {
            "rotation_rate": rotation_rate(robot, m),
            "off_axis_rate_l2": off_axis_rate_l2(robot),
            "upright_after_turn": upright_after_turn(robot, m),
            "joint_torque_l2": joint_torque_l2(robot),
        }
        return weighted_reward(terms, weights, CONTROL_DT)

    def terminated(robot: RobotState, p: Params) -> jax.Array:
        return trunk_clearance(robot) < 0.0

    def init_memory() -> Memory:
        zero = jnp.zeros(())
        return Memory(
            rotation=zero,
            max_rotation=zero,
            airborne_rotation=zero,
            upright_steps=jnp.zeros((), jnp.int32),
            heading=zero,
        )

    def update_memory(m: Memory, robot: RobotState, p: Params) -> Memory:
        step_turn = turned(robot)
        rotation = m.rotation + step_turn
        max_rotation = jnp.maximum(m.max_rotation, rotation)
        landed = on_feet_after_turn(max_rotation, robot)
        return Memory(
            rotation=rotation,
            max_rotation=max_rotation,
            airborne_rotation=m.airborne_rotation + airborne_part(step_turn, on_ground(robot)),
            upright_steps=jnp.where(landed, m.upright_steps + 1, 0),
            heading=heading(robot),
        )

    def success(m: Memory, robot: RobotState, p: Params, terminated: jax.Array) -> jax.Array:
        return (~terminated) & flipped(m) & (m.upright_steps >= hold_steps)

    def command(p: Params) -> jax.Array:
        return jnp.zeros((0,))

    return Task(
        name=name,
        description=description,
        scene="scene_acrobatics.xml",
        episode_length=episode_length,
        curriculum=CurriculumSpec(
            kind="task-driven",
            quantity="termination penalty",
            unit="weight",
            threshold=threshold,
            step=step,
            value=curriculum.termination_penalty,
            window=CURRICULUM_WINDOW,
        ),
        params=params,
        reward=reward,
        terminated=terminated,
        init_memory=init_memory,
        update_memory=update_memory,
        success=success,
        command=command,
        episode_stats=lambda m: {
            "max_rotation": m.max_rotation,
            "airborne_rotation": m.airborne_rotation,
            # a flip lands facing the way it started: a CPU barrel roll with yaw
            # unpenalised landed 76 deg off on average
            "heading_change_deg": jnp.degrees(jnp.abs(m.heading)),
        },
        contact_pairs=FLOOR_PAIRS,
        action_scale=action_scale,
    )
