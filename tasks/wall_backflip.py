"""Wall backflip: run at a wall, push off it with the feet into a backward flip, land on
the feet. An assistive force from the wall helps while the feet touch it; the curriculum
(curricula/wall_backflip.py) stands the wall up from 45 deg to vertical, then fades the
help out, so at mu = 1 the flip is the robot's own.

The wall is a mocap slab (assets/scene_wall.xml) placed from mu at each reset. Reward
terms, sign-free with signed weights below:
- `run_at_wall`: forward speed (capped) until the first foot touches the wall;
- `pitch_rate`: backward pitch rate after the wall contact, until a full turn is done
  (half of it while a foot or calf is on the floor: a flip, not a tumble; as the flips);
- `landing_upright`: after the full turn, how upright the trunk is (`posture.uprightness`:
  1 level, 1/2 at 20 deg; graded, so a landing pitched back learns to level out);
- `overturn_rate`: backward pitch rate after the full turn, a cost (the `overturn_cost`
  option, per rad turned past 2 pi; off by default): a landing that keeps the flip's spin
  rears back onto the hind legs and never holds its feet;
- `joint_torque_l2`;
- early termination (the trunk hits the ground, the robot leaves the lane): a fixed
  penalty, or with the `penalty_ramp` option one phased in from 0 over the first stretch
  of mu, before the wall rises, as the flips' curriculum does.
The assistive force is a wrench on the trunk (lift and a backward pitching torque),
applied in a control step when a foot touched the wall in the one before; the
`assist_gain` option scales it at its fullest (it still fades out to none at mu = 1).
Success: the feet touch the wall, the trunk turns a full 2 pi backwards from its level
start (at least pi of it off the floor after the touch), the robot lands on its feet and
stays on them 0.5 s, with zero assistive force (only at mu = 1).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
from flax import struct

from mjx_skills.curricula import wall_backflip as curriculum
from mjx_skills.posture import touching, trunk_clearance, uprightness
from mjx_skills.rewards import forward_velocity, joint_torque_l2
from mjx_skills.robot import GO1, RobotState
from mjx_skills.task import CONTROL_DT, CurriculumSpec, Task, weighted_reward
from mjx_skills.tasks.rotation import (
    AIRBORNE_TURN,
    FLOOR_PAIRS,
    FULL_TURN,
    airborne_part,
    flight_weighted,
    on_feet_after_turn,
)

EPISODE_SECONDS = 2.5  # the run-up, the flip and 0.5 s on the feet (option episode_seconds)
WALL_BASE_X = 1.5  # m: where the wall's face meets the floor
WALL_HALF_SIZE = (0.05, 2.0, 1.0)  # the slab of scene_wall.xml: thickness, width, length
MAX_SPEED = 3.0  # m/s: running faster at the wall earns no more
MAX_PITCH_RATE = 15.0  # rad/s: pitch rate beyond this earns no more
LANE_HALF_WIDTH = 1.0  # m
HOLD_STEPS = 50  # 0.5 s on the feet after the turn
TERMINATION_PENALTY = 2.0
# Full help: about the robot's weight (125 N) upwards and a backward pitching torque. Half of
# that only let the robot rear up at the wall; twice it (assist_gain 2) turned the mode a
# full 2 pi on average but landed 1 % against 14 % (benchmarks/results/
# skills_cpu_probes.json, wall_backflip_penalty_ramp_and_assist_gain).
ASSIST_LIFT = 120.0  # N
ASSIST_PITCH_TORQUE = 40.0  # N m

WALL_PAIRS = GO1.pairs_with("wall")  # trunk, 4 feet, 4 calves
FEET_ON_WALL = slice(1, 5)  # the foot pairs within WALL_PAIRS
ON_FLOOR = slice(len(WALL_PAIRS), len(WALL_PAIRS) + len(FLOOR_PAIRS))  # feet, calves

WEIGHTS = {
    "run_at_wall": 1.0,
    "pitch_rate": 1.0,
    "landing_upright": 2.0,
    "overturn_rate": 0.0,  # -overturn_cost
    "joint_torque_l2": -2e-4,
}
# R_bar: a run-up at ~2.5 m/s earns ~1.5 before the wall (0.6 s), a full turn ~6.3 of pitch
# rate, and each second on the feet after it 2.0; a flip landed with 0.5 s to spare is ~9.
# 7.0 asks for full turns that mostly land before the wall steepens or the help fades; a
# step of 0.02 changes the wall by 1.8 deg (first half) or the help by 4 % (second half).
# The curriculum judges sampled episodes: on the CPU (128 envs) a checkpoint whose mode
# landed 34 % of its flips off the easiest wall (return 7.1) landed 4 % sampling (return
# 4.6); R_bar 5 there let mu into the penalty ramp, but landed no more (benchmarks/results/
# skills_cpu_probes.json, wall_backflip_rbar_5). The same run forked with the noise's std
# capped at 0.3 (ppo.max_action_std) landed 26-39 % sampling and took mu through the whole
# penalty ramp to 0.22 in 80 min (wall_backflip_rbar_5_cap_0.3), where a fall costing 10
# held it 840 iterations. At a cost of 4 mu climbed to the vertical wall and 0.7, but the
# landings fell from ~30 % to 6-9 %: R_bar on the return cannot tell a landing from a cheap
# fall (wall_backflip_rbar_5_cap_0.3_penalty_4). Judging the landed share instead
# (--curriculum-metric landed_flip --curriculum-threshold 0.25) kept 13-20 % up the wall
# and, from mu 0.7, brought them back to 15 % and on to 0.8 (wall_backflip_landing_gate_*;
# those shares undercount: the turn was then counted from the wall touch, see Memory).
THRESHOLD = 7.0
STEP = 0.02
# Joint-target reach, rad per unit of action (the default is 0.5), as the backflip's. CPU,
# 128 envs, lr 1e-3, seed 0, 30 min: at 0.8 the first full turn came at iteration 242
# against 428 at 0.5, and the mean episode's largest turn at iteration 780 was 4.2 rad
# against 3.0 (benchmarks/results/action_scale_cpu.json). mu stayed 0 in both.
ACTION_SCALE = 0.8


@struct.dataclass
class Params:
    wall_angle: jax.Array  # rad from the floor
    assist: jax.Array  # the assistive force in units of the full one (ASSIST_*), in [0, gain]
    termination_penalty: jax.Array


@struct.dataclass
class Memory:
    touched_wall: jax.Array  # a foot has touched the wall (bool)
    # backward pitch accumulated since the episode's start (rad), when the trunk is level,
    # so a flip back to level is 2 pi however far the robot reared up before its feet met
    # the wall (counted from the touch, sampled flips at mu 0.84 that had reared up ~25 deg
    # on average ended upright ~5.9 rad on: no landing paid, none counted;
    # benchmarks/results/NOTES.md)
    rotation: jax.Array
    max_rotation: jax.Array
    airborne_rotation: jax.Array  # the part turned after the touch, no foot or calf down
    upright_steps: jax.Array  # int32, consecutive steps on the feet after the full turn
    held: jax.Array  # HOLD_STEPS reached (bool)


def params(
    mu: jax.Array,
    penalty_ramp: float = 0.0,
    termination_penalty: float = TERMINATION_PENALTY,
    assist_gain: float = 1.0,
) -> Params:
    stage = curriculum.stage(mu, penalty_ramp)
    penalty = termination_penalty * curriculum.penalty_scale(mu, penalty_ramp)
    return Params(
        wall_angle=jnp.deg2rad(curriculum.wall_angle(stage)).astype(jnp.float32),
        assist=jnp.asarray(assist_gain * curriculum.assist_scale(stage), jnp.float32),
        termination_penalty=jnp.asarray(penalty, jnp.float32),
    )


def place_wall(p: Params) -> tuple[jax.Array, jax.Array]:
    """The slab tilted back by (90 deg - angle) about the lateral axis, its robot-facing
    face meeting the floor at WALL_BASE_X."""
    tilt = 0.5 * math.pi - p.wall_angle
    along = jnp.stack([jnp.sin(tilt), 0.0, jnp.cos(tilt)])  # the slab's long axis
    normal = jnp.stack([jnp.cos(tilt), 0.0, -jnp.sin(tilt)])  # its thickness axis
    base = jnp.asarray([WALL_BASE_X, 0.0, 0.0])
    centre = base + WALL_HALF_SIZE[2] * along + WALL_HALF_SIZE[0] * normal
    quat = jnp.stack([jnp.cos(tilt / 2), 0.0, jnp.sin(tilt / 2), 0.0])
    return centre[None, :], quat[None, :]


def feet_on_wall(contacts: jax.Array) -> jax.Array:
    return touching(contacts, FEET_ON_WALL)


def assist(p: Params, contacts: jax.Array) -> jax.Array:
    """World-frame wrench (force, torque) on the trunk: help while the feet are on the
    wall, scaled by the curriculum."""
    full = jnp.asarray([0.0, 0.0, ASSIST_LIFT, 0.0, -ASSIST_PITCH_TORQUE, 0.0])
    return jnp.where(feet_on_wall(contacts), p.assist, 0.0) * full


def on_floor(robot: RobotState) -> jax.Array:
    return touching(robot.contacts, ON_FLOOR)


def backward_pitch_rate(robot: RobotState) -> jax.Array:
    return -robot.trunk_ang_vel[1]  # nose-up is negative about the trunk's y (left) axis


def paid_pitch_rate(robot: RobotState) -> jax.Array:
    """The backward pitch rate that rewards and costs read: none forwards, capped."""
    return jnp.clip(backward_pitch_rate(robot), 0.0, MAX_PITCH_RATE)


def turn_done(m: Memory) -> jax.Array:
    """The full 2 pi has been reached this episode (the furthest rotation, not the total)."""
    return m.max_rotation >= FULL_TURN


# Reward terms: sign-free, named <quantity>[_<kernel>].
def run_at_wall(robot: RobotState, m: Memory) -> jax.Array:
    return jnp.where(m.touched_wall, 0.0, forward_velocity(robot, MAX_SPEED))


def pitch_rate(robot: RobotState, m: Memory) -> jax.Array:
    rate = flight_weighted(paid_pitch_rate(robot), on_floor(robot))
    return jnp.where(m.touched_wall & ~turn_done(m), rate, 0.0)


def landing_upright(robot: RobotState, m: Memory) -> jax.Array:
    return jnp.where(turn_done(m), uprightness(robot), 0.0)


def overturn_rate(robot: RobotState, m: Memory) -> jax.Array:
    return jnp.where(turn_done(m), paid_pitch_rate(robot), 0.0)


def reward(
    robot: RobotState,
    action: jax.Array,
    last_action: jax.Array,
    p: Params,
    m: Memory,
    weights: dict[str, float] = WEIGHTS,
):
    terms = {
        "run_at_wall": run_at_wall(robot, m),
        "pitch_rate": pitch_rate(robot, m),
        "landing_upright": landing_upright(robot, m),
        "overturn_rate": overturn_rate(robot, m),
        "joint_torque_l2": joint_torque_l2(robot),
    }
    return weighted_reward(terms, weights, CONTROL_DT)


def terminated(robot: RobotState, p: Params) -> jax.Array:
    return (trunk_clearance(robot) < 0.0) | (jnp.abs(robot.trunk_pos[1]) > LANE_HALF_WIDTH)


def init_memory() -> Memory:
    no, zero = jnp.zeros((), bool), jnp.zeros(())
    return Memory(
        touched_wall=no,
        rotation=zero,
        max_rotation=zero,
        airborne_rotation=zero,
        upright_steps=jnp.zeros((), jnp.int32),
        held=no,
    )


def update_memory(m: Memory, robot: RobotState, p: Params) -> Memory:
    touched = m.touched_wall | feet_on_wall(robot.contacts)
    turned = backward_pitch_rate(robot) * CONTROL_DT
    rotation = m.rotation + turned
    max_rotation = jnp.maximum(m.max_rotation, rotation)
    upright = jnp.where(on_feet_after_turn(max_rotation, robot), m.upright_steps + 1, 0)
    return Memory(
        touched_wall=touched,
        rotation=rotation,
        max_rotation=max_rotation,
        airborne_rotation=m.airborne_rotation
        + jnp.where(touched, airborne_part(turned, on_floor(robot)), 0.0),
        upright_steps=upright,
        held=m.held | (upright >= HOLD_STEPS),
    )


def landed_flip(m: Memory) -> jax.Array:
    """The flip off the wall, landed and held on the feet, with or without help: success
    but for the help, which is gone only at mu = 1, so before that progress reads here."""
    flipped = turn_done(m) & (m.airborne_rotation >= AIRBORNE_TURN)
    return m.touched_wall & flipped & m.held


def success(m: Memory, robot: RobotState, p: Params, terminated: jax.Array) -> jax.Array:
    unaided = p.assist == 0.0
    return (~terminated) & landed_flip(m) & unaided


def make(
    penalty_ramp: float = 0.0,
    termination_penalty: float = TERMINATION_PENALTY,
    assist_gain: float = 1.0,
    episode_seconds: float = EPISODE_SECONDS,
    overturn_cost: float = 0.0,
    landing_weight: float = WEIGHTS["landing_upright"],
) -> Task:
    """The task, with its options:
    - `penalty_ramp`: the first stretch of mu (a share of it in [0, 0.5]) that phases in
      the termination penalty from 0 at the easiest wall before the wall rises (0: no
      ramp, the penalty fixed);
    - `termination_penalty`: that penalty's full size (return units);
    - `assist_gain`: the help at its fullest, a multiple of ASSIST_LIFT and
      ASSIST_PITCH_TORQUE (it still fades to 0 at mu = 1);
    - `episode_seconds`: the first full turns come ~1.8 s in; on the CPU 3.5 s landed no
      more of them than 2.5 s (benchmarks/results/skills_cpu_probes.json,
      wall_backflip_episode_3.5s);
    - `overturn_cost`: the cost of each rad turned backwards past the full turn
      (`overturn_rate`'s weight, negated; 1 takes back what the turn paid for it). At 1
      on the CPU the landings at 42-48 N of help collapsed as without it, the turn
      shrinking short of 2 pi (wall_backflip_overturn_cost_1);
    - `landing_weight`: `landing_upright`'s weight, per second on the feet after the
      turn. At 2 a landing paid 0.2-0.55 of a ~5.5 return, so landing and falling short
      earned about the same, and a CPU fork at 36 N of help drifted to 8 % landed on its
      mode; at 6 the same fork held 45 %, and run on it reached mu = 1, where its best
      checkpoint succeeds in 80 % of 256 episodes on its mode (38 % sampled)
      (wall_backflip_landing_weight_6_to_mu_1: one lineage of forks, not yet the default).
    """
    if not 0.0 <= penalty_ramp <= 0.5:
        raise ValueError(f"penalty_ramp must be in [0, 0.5], got {penalty_ramp}")
    if not 0.0 <= termination_penalty <= 100.0:
        raise ValueError(f"termination_penalty must be in [0, 100], got {termination_penalty}")
    if not 0.0 < assist_gain <= 4.0:
        raise ValueError(f"assist_gain must be in (0, 4], got {assist_gain}")
    if not 1.5 <= episode_seconds <= 10.0:
        raise ValueError(f"episode_seconds must be in [1.5, 10], got {episode_seconds}")
    if not 0.0 <= overturn_cost <= 10.0:
        raise ValueError(f"overturn_cost must be in [0, 10], got {overturn_cost}")
    if not 0.0 <= landing_weight <= 100.0:
        raise ValueError(f"landing_weight must be in [0, 100], got {landing_weight}")
    weights = WEIGHTS | {"overturn_rate": -overturn_cost, "landing_upright": landing_weight}
    task_params = functools.partial(
        params,
        penalty_ramp=penalty_ramp,
        termination_penalty=termination_penalty,
        assist_gain=assist_gain,
    )
    return Task(
        name="wall_backflip",
        description="Run at a wall, flip backwards off it, land on the feet (unaided at mu = 1).",
        scene="scene_wall.xml",
        episode_length=round(episode_seconds / CONTROL_DT),
        curriculum=CurriculumSpec(
            kind="environment-driven",
            quantity="wall angle",
            unit="deg",
            threshold=THRESHOLD,
            step=STEP,
            value=lambda mu: curriculum.wall_angle(curriculum.stage(mu, penalty_ramp)),
            also={  # read off the params, so the log shows what the envs get
                "assist_force_N": lambda mu: task_params(mu).assist * ASSIST_LIFT,
                "termination_penalty": lambda mu: task_params(mu).termination_penalty,
            },
        ),
        params=task_params,
        reward=functools.partial(reward, weights=weights),
        terminated=terminated,
        init_memory=init_memory,
        update_memory=update_memory,
        success=success,
        command=lambda p: jnp.stack([p.wall_angle, p.assist]),
        episode_stats=lambda m: {
            "max_rotation": m.max_rotation,
            "airborne_rotation": m.airborne_rotation,
            "touched_wall": m.touched_wall.astype(jnp.float32),
            "landed_flip": landed_flip(m).astype(jnp.float32),
        },
        contact_pairs=WALL_PAIRS + FLOOR_PAIRS,
        place_mocap=place_wall,
        assist=assist,
        action_scale=ACTION_SCALE,
    )


TASK = make()
