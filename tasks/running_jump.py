"""Running jump: run up and clear an obstacle whose height the curriculum raises
(environment-driven), from none at mu = 0 to the target height (0.40 m) at mu = 1.

The obstacle is a mocap box across the run-up (assets/scene_obstacle.xml), placed from
mu at each reset. The paper's reward terms, sign-free with signed weights below:
- `forward_velocity`: the trunk's forward speed, capped (run at the obstacle);
- `joint_torque_l2`;
- `trajectory_deviation_l2`: squared distance of the trunk's height from a guiding
  trajectory, a clamped cubic spline of height over forward position that rises over the
  obstacle, whose knots follow the obstacle's height (so the robot jumps, instead of
  stopping before the obstacle or pushing through it);
- `rear_trajectory_deviation_l2` (off by default, the `rear_guide_weight` option): the same
  distance for the trunk's rear end, the hind hips, at its own forward position, so the
  trunk pitches with the guide (nose down past the peak) and lifts the hind legs over the
  obstacle (not one of the paper's terms; see REAR_GUIDE_WEIGHT for why);
- `obstacle_contact`: 1 while any robot geom (trunk, feet, calves) touches the obstacle
  (once its top is above the floor: below it, only feet sunk into the floor reach it);
- `obstacle_first_contact`: 1 at the step of the episode's first such contact, a one-off
  cost (`TOUCH_COST`, the `touch_cost` option) that makes a touched run pay less than a
  clean one (success needs no contact), small enough not to make stopping pay (WEIGHTS);
- `upright_after_passing`: once the trunk is past the obstacle, how upright it is
  (`posture.uprightness`: 1 level, 1/2 at 20 deg), paid every step: the landing the
  success detector asks for (not one of the paper's terms; see WEIGHTS for why);
- early termination (falling, tilting over, leaving the lane), with a fixed penalty;
  a touch of the obstacle ends the episode too (`touch_ends`, on by default), at no
  penalty beyond the touch's own cost (see TOUCH_ENDS).
The policy sees the obstacle's height; only the full observation says where it is.
Success: the trunk passes the obstacle's far side without any contact with it, lands on
its feet and stays on them (upright, trunk clear of the ground) for 1 s.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_skills.curricula import running_jump as curriculum
from mjx_skills.posture import on_feet, touching, trunk_clearance, uprightness
from mjx_skills.rewards import forward_velocity, joint_torque_l2
from mjx_skills.robot import FRONT_LEGS, GO1, HIND_LEGS, RobotState, rotate
from mjx_skills.spline import ClampedSpline
from mjx_skills.task import CONTROL_DT, CurriculumSpec, Task, weighted_reward

EPISODE_LENGTH = 300  # 3 s: 1.5 m of run-up, the jump, and 1 s on the feet after it
OBSTACLE_X = 1.6  # m: the obstacle's centre (its front face is 1.575 m ahead of the start)
# The box of scene_obstacle.xml: a hurdle, 5 cm deep, 4 m wide. It was 0.2 m deep: at low
# heights, a foot put on its top counted as a touch, and the policy's mode, which plays
# nearly the same episode every time, touched it in every evaluation while its samples
# cleared (skills_cpu_probes.json, running_jump_entropy_cost_from_scratch). Resumed at the
# same checkpoint, the hurdle halved the touched episodes (39 % against 76 %) and more
# than doubled the successes (49 % against 21 %; running_jump_obstacle_depth). MJX's
# contacts with it are right where MuJoCo C's capsule-box test misses a calf that passes
# through a thin box (benchmarks/results/contact_check.json).
OBSTACLE_HALF_SIZE = (0.025, 2.0, 0.5)
RUN_HEIGHT = 0.28  # m: the trunk's height when running (the home pose's)
JUMP_CLEARANCE = 0.25  # m: trunk centre above the obstacle's top at the peak (legs tucked)
KNOTS_X = (-0.9, -0.45, 0.0, 0.45, 0.9)  # m from the obstacle's centre
KNOTS_LIFT = (0.0, 0.7, 1.0, 0.7, 0.0)  # each knot's share of the peak's rise
MAX_SPEED = 3.0  # m/s: forward speed beyond this earns no more
MAX_TILT = 1.0  # rad between the trunk's up axis and the world's
LANE_HALF_WIDTH = 1.0  # m: the run-up lane; the obstacle is wider, so it cannot be avoided
HOLD_STEPS = 100  # 1 s on the feet after landing
# A fall costs 2, as in locomotion. With 5 a CPU run (128 envs, seed 0) first learned to
# stand still and ran at 0.18 m/s after 500 iterations; with 2 it ran at 0.79 m/s
# (benchmarks/results/skills_cpu_probes.json). A fall also forfeits the rest of the
# episode's forward-velocity reward, so it stays the worse outcome.
TERMINATION_PENALTY = 2.0
TOUCH_COST = 1.0  # the first robot-obstacle contact of an episode (see WEIGHTS)
# The cost of each second of robot-obstacle contact (0.1 a step; the `contact_cost`
# option). Both 15-min GPU runs that climbed past 0.27 m collapsed to standing still, and
# in both the contact term grew with the falls, past the forward reward (skills.json): a
# robot held against or on the hurdle (such rest states exist: benchmarks/hurdle_rest.py)
# pays more by staying than by falling (2). On a CPU checkpoint with the obstacle raised
# 7 cm at once, 10 replayed the collapse, 1 stopped short later without the falls, and 0
# parked on the hurdle instead (skills_cpu_probes.json,
# running_jump_raised_obstacle_contact_cost_0_vs_10). 0 is untested on a GPU.
CONTACT_COST = 10.0
# A touch of the obstacle ends the episode, at no cost beyond the touch's own (the
# `touch_ends` option; 0 lets it go on, as every GPU run so far did). Success needs no
# contact, and by the weights, once clearing fails every way of going on pays less than
# standing still: a run held at the hurdle pays contact and then a fall, and at contact
# cost 0 parking on it ties with standing. Ended at the touch, a touched run keeps its
# run-up, between standing (~0) and a clean jump (~6; the measured pair is under R_bar),
# and R_bar is passed only by clean clearances. Evidence: benchmarks/results/NOTES.md (the
# GPU collapse traced; the CPU probes running_jump_raised_obstacle_touch_ends and
# _touch_ends_from_scratch).
TOUCH_ENDS = True
# The weight of the centre's guide term (return units per m^2 per s; the `guide_weight`
# option). Where the runs clear the hurdle it costs ~0.45 of a ~6 return
# (jump_style_rear_guide.json). At 0.40 m the runs' trunks peak at 0.49-0.54 m where the
# guide asks 0.65 m, and pass or graze the hurdle's top by under 1 cm. A heavier guide did
# not raise them: the rear-guide run's 0.355-m checkpoint forked at 60 for 150 iterations
# peaked at 0.489 m in training against 0.490 and its mode's trunk cleared by 1.7 cm against
# 2.1 (running_jump_guide_probe_h100.json; one fork, untested from scratch).
GUIDE_WEIGHT = 20.0
# The weight of the rear guide term (return units per m^2 per s; the `rear_guide_weight`
# option; the centre's is GUIDE_WEIGHT). Both GPU runs that reached 0.36 m (14-15 min) reared
# 45-55 deg before the hurdle; the one whose best checkpoint cleared 0.40 m in 79 % of
# 1000 episodes (a5f4e10) was nose down 28-52 deg when its hind legs crossed it and its
# hind calves passed 3-5 cm over, while the other (7a95487) was still 38-43 deg nose up
# there and caught 0.40 m with them in every episode (jump_style_running_jump.json). The
# centre's term cannot tell them apart: where both clear it cost 0.45 of the return for
# each; the rear end's at the same weight cost 0.37 and 0.47, most of the difference
# within 0.6 m of the hurdle (jump_style_rear_guide.json). Trained at 40 on an H200 for
# 15 min (042e09c, seed 0), it did lift the hind legs: their touches fell from 8-11 % of
# training episodes per height above 0.29 m to 2-4 %, and the mode went over 0.355 m
# nose down with its hind calves 6-7 cm clear. But the trunk took their place (3-15 % per
# height; at 0.40 m the mode's trunk caught the hurdle in 93.5 % of 1000 episodes), the
# success per height stayed 0.70-0.81, under the rule's 0.85, and mu 0.9 came at 14.6
# min against 12.9 without (skills.json running_jump). So off by default.
REAR_GUIDE_WEIGHT = 0.0

# the pairs of assets/scene_obstacle.xml the task reads, in this order
OBSTACLE_PAIRS = GO1.pairs_with("obstacle")  # trunk, 4 feet, 4 calves
FOOT_FLOOR_PAIRS = tuple(f"{foot}_floor" for foot in GO1.feet)
# Which part of the robot touched the obstacle, for the episode stats: a touch by the hind
# legs asks for another fix (a higher take-off, legs tucked) than one by the front legs or
# the trunk, and a 15-min GPU run's frames alone could not tell them apart. A row each of
# OBSTACLE_PAIRS's mask (its pairs are named <robot geom>_obstacle).
TOUCHING_PARTS = ("trunk", "front_legs", "hind_legs")
PART_MASKS = np.array(
    [
        [pair.startswith(GO1.trunk_geom) for pair in OBSTACLE_PAIRS],
        [pair.startswith(tuple(f"{leg}_" for leg in FRONT_LEGS)) for pair in OBSTACLE_PAIRS],
        [pair.startswith(tuple(f"{leg}_" for leg in HIND_LEGS)) for pair in OBSTACLE_PAIRS],
    ]
)

WEIGHTS = {
    "forward_velocity": 1.0,
    "joint_torque_l2": -2e-4,
    "trajectory_deviation_l2": -GUIDE_WEIGHT,
    "rear_trajectory_deviation_l2": -REAR_GUIDE_WEIGHT,
    "obstacle_contact": -CONTACT_COST,
    # Not among the paper's terms. At 0.1 a step alone, a toe clipping the obstacle cost
    # ~0.3 of a ~6 return: a GPU run's mode touched it in every evaluation from mu 0.2 on
    # and the threshold rule advanced on those returns (fe1c145, skills.json). A one-off
    # cost makes a touched run earn less than a clean one. At 3 a touching CPU checkpoint
    # stopped running (with discount 0.99 the cost, due in one step, outweighs the forward
    # reward given up by slowing before the obstacle); at 1 it ran on and cleared more
    # often (skills_cpu_probes.json, touch_cost). Untested on a GPU.
    "obstacle_first_contact": -TOUCH_COST / CONTROL_DT,
    # Not among the paper's terms. Without it, a 15-min H200 run (96f43e2) cleared 0.27 m
    # in 55-75 % of its episodes but landed in 1-11 %: past the obstacle the trunk was
    # tilted over 26 deg in 53 % of the steps (20 deg of pitch, 16 of roll on average),
    # bounding on without falling, so the 1 s upright that success asks for never came
    # (the longest upright stretch was ~0.3 s; skills.json). A fall costs only 2 and a
    # tilt nothing; the flips needed the same kind of term (`upright_after_turn` in
    # tasks/rotation.py).
    "upright_after_passing": 1.0,
}
# R_bar: the rule judges the success rate (JUDGED), not the paper's return, because a clean
# jump earns less the higher the obstacle. In a 15-min H100 run alone (a5f4e10, seed 0,
# return against 5.5) an episode that cleared untouched returned ~7.4 over 0.1-0.2 m,
# ~6.6 at 0.27 m and 5.2-5.7 at 0.36 m (it runs slower into a higher jump and strays
# further from the guide); a touched one ends with ~0.1. So 5.5 asked ~83 % untouched
# episodes at 0.27 m and more than all of them at 0.364 m, where mu stopped for the last
# 842 iterations (4.2 min) with 88 % of the training episodes succeeding, its window return
# at most 5.31, while its best checkpoint, from that height, succeeded in 79 % of 1000
# episodes over 0.40 m (skills.json running_jump). The windows that passed 5.5 had 81-94 %
# success below 0.3 m and 91-94 % above it, the stricter there for the lower return. At
# 0.85 the sampled episodes of a window (num_envs of them) must succeed that often at every
# height; on that run's episodes at 0.364 m, 33 of 56 windows would have passed, the first
# after 5, and above 0.3 m each step ~3 windows sooner (untested on a GPU).
# With no obstacle yet (mu 0), success is running past its place and staying up 1 s: in
# that run windows reached 0.85 by iteration ~150, the return's 5.5 at 210.
# Earlier runs on the return: with touch_ends off the pooled rule at 5.5 advanced while
# 50-64 % succeeded and the policy collapsed at 0.274 m (fe1c145); on one iteration's
# episodes it advanced on survivors alone (curricula/threshold.py).
# The step of 0.02 raises the obstacle 9 mm (0.45 m over 50 advances): a policy that clears
# one height clears the next with the same motion, scaled slightly.
JUDGED = "success"
JUDGED_THRESHOLD = 0.85
THRESHOLD = 5.5  # the return's R_bar, for a run that asks for the paper's rule
STEP = 0.02
# The exploration noise's std is capped at 0.3 from the first curriculum step that puts the
# obstacle's top above the floor (`cap_from_mu`: mu 0.12, 4 mm, at the default 0.40 m;
# below it the noise is brax's own, std ~0.7-0.85). In a 15-min H100 run
# (5a6ef46, seed 0) uncapped, the mode's evaluations at the current height averaged 3.5 %
# success above 0.1 m and 0.3 % above 0.2 m, while ~90 % of the sampled episodes cleared
# the obstacle and few stayed upright after it (training success 0.09-0.28). Capped, in
# the same call beside it, the mode averaged 83 % and 77 %, the samples ~92 %, and at its
# last height, 0.274 m, 89 % of 1000 sampled episodes succeeded (skills.json running_jump;
# frames looked at: a jump over the 0.274 m hurdle, landed, running on). The curriculum
# judges sampled episodes and success is judged on the mode: the cap keeps them close.
# Near the top 0.3 is too wide: at 0.364 m the rear-guide run's last checkpoint succeeds in
# 97.7 % on its mode and 56.3 % sampled (87.9 % at a cap of 0.2), under the rule's 85 %
# (noise_curve_running_jump.json); the `running_jump` recipe caps it at 0.2 from mu 0.7.
# From scratch with it (d5a1d08, alone on an H200, seed 0) mu went from 0.7 to 0.94 in 400
# iterations (042e09c's run, at 0.3: 1330 from 0.7 to 0.9), and after 11.8 min the mode
# succeeded in 96.1 % of 1000 episodes over 0.40 m (skills.json running_jump). The cap
# stays 0.3 here, from the first step: lower from the start is untested.
ACTION_STD_CAP = 0.3


def cap_from_mu(obstacle_height: float) -> float:
    """The first mu on the curriculum's STEP grid whose obstacle top is at or above the
    floor: where ACTION_STD_CAP starts."""
    return round(math.ceil(curriculum.mu_at_floor(obstacle_height) / STEP) * STEP, 6)


GUIDE = ClampedSpline.through(KNOTS_X)


@struct.dataclass
class Params:
    obstacle_height: jax.Array  # m, top of the obstacle above the floor
    termination_penalty: jax.Array  # the cost of a fall (TERMINATION_PENALTY)
    touch_ends: jax.Array  # bool: a touch of the obstacle ends the episode


@struct.dataclass
class Memory:
    touched_parts: jax.Array  # [3] bool: which of TOUCHING_PARTS touched the obstacle so far
    passed: jax.Array  # the whole trunk is past the obstacle's far side (bool)
    landed: jax.Array  # a foot touched the floor after passing (bool)
    upright_steps: jax.Array  # int32, consecutive steps on the feet since landing
    held: jax.Array  # HOLD_STEPS on the feet were reached after landing (bool)
    max_height: jax.Array  # the trunk's highest point this episode (m)

    @property
    def touched(self) -> jax.Array:
        """Any robot-obstacle contact so far (bool)."""
        return jnp.any(self.touched_parts)


def guide_knots(obstacle_height: jax.Array) -> jax.Array:
    """Knot heights of the guiding trajectory: flat at the running height while the
    obstacle is low, rising to `JUMP_CLEARANCE` above its top when it is not."""
    lift = jnp.maximum(0.0, obstacle_height + JUMP_CLEARANCE - RUN_HEIGHT)
    return RUN_HEIGHT + lift * jnp.asarray(KNOTS_LIFT)


def guide_height(obstacle_height: jax.Array, x: jax.Array) -> jax.Array:
    """The guiding trajectory's trunk height at forward position x (m, world)."""
    return GUIDE(guide_knots(obstacle_height), x - OBSTACLE_X)


def place_obstacle(p: Params) -> tuple[jax.Array, jax.Array]:
    """The obstacle's mocap pose: the tall box lowered so its top is at the height."""
    pos = jnp.stack([OBSTACLE_X, 0.0, p.obstacle_height - OBSTACLE_HALF_SIZE[2]])
    return pos[None, :], jnp.asarray([[1.0, 0.0, 0.0, 0.0]])


def guide_deviation_l2(point: jax.Array, p: Params) -> jax.Array:
    """Squared height of a world point ([3]) above or below the guide at its own forward
    position: the trunk's centre and its rear end are held to the one guide."""
    return jnp.square(point[2] - guide_height(p.obstacle_height, point[0]))


# Reward terms: sign-free, named <quantity>[_<kernel>].
def trajectory_deviation_l2(robot: RobotState, p: Params) -> jax.Array:
    return guide_deviation_l2(robot.trunk_pos, p)


def rear_point(robot: RobotState) -> jax.Array:
    """[3] world position of the trunk's rear end: the midpoint of the hind hips, where the
    hind legs hang from."""
    return robot.trunk_pos + rotate(robot.trunk_quat, jnp.asarray([-GO1.hip_offset_x, 0.0, 0.0]))


def rear_trajectory_deviation_l2(robot: RobotState, p: Params) -> jax.Array:
    return guide_deviation_l2(rear_point(robot), p)


def obstacle_contact_by_part(robot: RobotState, p: Params) -> jax.Array:
    """[3] bool: which of TOUCHING_PARTS touches the obstacle. A top below the floor is
    under it: what touches it there is a foot sunk into the soft floor (1.4-2.3 cm at
    times), not a robot that failed to clear it, so nothing counts until the top is above
    the floor."""
    pairs = robot.contacts[: len(OBSTACLE_PAIRS)] > 0.0
    return jnp.any(jnp.asarray(PART_MASKS) & pairs, 1) & (p.obstacle_height > 0.0)


def obstacle_contact(robot: RobotState, p: Params) -> jax.Array:
    """1 while any robot geom touches the obstacle (the parts cover every pair)."""
    return jnp.any(obstacle_contact_by_part(robot, p)).astype(jnp.float32)


def obstacle_first_contact(robot: RobotState, p: Params, m: Memory) -> jax.Array:
    return jnp.where(m.touched, 0.0, obstacle_contact(robot, p))


def upright_after_passing(robot: RobotState, m: Memory) -> jax.Array:
    return jnp.where(m.passed, uprightness(robot), 0.0)


def feet_on_floor(robot: RobotState) -> jax.Array:
    return touching(robot.contacts, slice(len(OBSTACLE_PAIRS), None))


def past_obstacle(robot: RobotState) -> jax.Array:
    """The trunk's rear end is beyond the obstacle's far face."""
    rear = robot.trunk_pos[0] - GO1.trunk_half_sizes[0]
    return rear > OBSTACLE_X + OBSTACLE_HALF_SIZE[0]


def reward(
    robot: RobotState,
    action: jax.Array,
    last_action: jax.Array,
    p: Params,
    m: Memory,
    weights: dict[str, float] = WEIGHTS,
):
    terms = {
        "forward_velocity": forward_velocity(robot, MAX_SPEED),
        "joint_torque_l2": joint_torque_l2(robot),
        "trajectory_deviation_l2": trajectory_deviation_l2(robot, p),
        "rear_trajectory_deviation_l2": rear_trajectory_deviation_l2(robot, p),
        "obstacle_contact": obstacle_contact(robot, p),
        "obstacle_first_contact": obstacle_first_contact(robot, p, m),
        "upright_after_passing": upright_after_passing(robot, m),
    }
    return weighted_reward(terms, weights, CONTROL_DT)


def fell(robot: RobotState) -> jax.Array:
    """The trunk is down, tilted over, or out of the lane (around the obstacle)."""
    fallen = trunk_clearance(robot) < 0.0
    tilted = -robot.gravity[2] < jnp.cos(MAX_TILT)
    left_lane = jnp.abs(robot.trunk_pos[1]) > LANE_HALF_WIDTH
    return fallen | tilted | left_lane


def ended_by_touch(robot: RobotState, p: Params) -> jax.Array:
    """With `touch_ends`, the robot touches the obstacle."""
    return p.touch_ends & (obstacle_contact(robot, p) > 0.0)


def terminated(robot: RobotState, p: Params) -> jax.Array:
    return fell(robot) | ended_by_touch(robot, p)


def termination_penalty(robot: RobotState, p: Params) -> jax.Array:
    """A fall costs TERMINATION_PENALTY; an episode the touch alone ended costs nothing
    more (the touch paid `obstacle_first_contact`)."""
    return jnp.where(fell(robot), p.termination_penalty, 0.0)


def init_memory() -> Memory:
    no = jnp.zeros((), bool)
    return Memory(
        touched_parts=jnp.zeros(len(TOUCHING_PARTS), bool),
        passed=no,
        landed=no,
        upright_steps=jnp.zeros((), jnp.int32),
        held=no,
        max_height=jnp.zeros(()),
    )


def update_memory(m: Memory, robot: RobotState, p: Params) -> Memory:
    passed = m.passed | past_obstacle(robot)
    landed = m.landed | (passed & feet_on_floor(robot))
    upright = jnp.where(landed & on_feet(robot), m.upright_steps + 1, 0)
    return Memory(
        touched_parts=m.touched_parts | obstacle_contact_by_part(robot, p),
        passed=passed,
        landed=landed,
        upright_steps=upright,
        held=m.held | (upright >= HOLD_STEPS),
        max_height=jnp.maximum(m.max_height, robot.trunk_pos[2]),
    )


def success(m: Memory, robot: RobotState, p: Params, terminated: jax.Array) -> jax.Array:
    return (~terminated) & m.passed & ~m.touched & m.held


def command(p: Params) -> jax.Array:
    return jnp.atleast_1d(p.obstacle_height)


def episode_stats(m: Memory) -> dict[str, jax.Array]:
    return {
        "cleared": (m.passed & ~m.touched).astype(jnp.float32),
        "touched_obstacle": m.touched.astype(jnp.float32),
        **{
            f"touched_by_{part}": m.touched_parts[i].astype(jnp.float32)
            for i, part in enumerate(TOUCHING_PARTS)
        },
        "max_trunk_height": m.max_height,
    }


def make(
    obstacle_height: float = 0.40,
    touch_cost: float = TOUCH_COST,
    contact_cost: float = CONTACT_COST,
    touch_ends: float = float(TOUCH_ENDS),
    rear_guide_weight: float = REAR_GUIDE_WEIGHT,
    guide_weight: float = GUIDE_WEIGHT,
) -> Task:
    """The task with the obstacle's target height (m, at mu = 1), the cost of the
    episode's first contact with it (return units; 0 leaves the per-step cost alone), the
    cost of each second of contact (return units per s; 0 leaves the first contact's), and
    whether a touch ends the episode (1) or not (0; see TOUCH_ENDS), and the weight of the
    rear end's distance from the guide (0 leaves it out; see REAR_GUIDE_WEIGHT), and that of the
    centre's (see GUIDE_WEIGHT)."""
    top = 2 * OBSTACLE_HALF_SIZE[2]
    if not 0.0 < obstacle_height <= top:
        raise ValueError(f"obstacle_height must be in (0, {top:g}] m, got {obstacle_height}")
    costs = {
        "touch_cost": (touch_cost, 100.0),
        "contact_cost": (contact_cost, 1000.0),
        "rear_guide_weight": (rear_guide_weight, 1000.0),
        "guide_weight": (guide_weight, 1000.0),
    }
    for name, (value, high) in costs.items():
        if not 0.0 <= value <= high:
            raise ValueError(f"{name} must be in [0, {high:g}], got {value}")
    if touch_ends not in (0.0, 1.0):
        raise ValueError(f"touch_ends must be 0 or 1, got {touch_ends}")
    weights = WEIGHTS | {
        "obstacle_first_contact": -touch_cost / CONTROL_DT,
        "obstacle_contact": -contact_cost,
        "rear_trajectory_deviation_l2": -rear_guide_weight,
        "trajectory_deviation_l2": -guide_weight,
    }

    def params(mu: jax.Array) -> Params:
        return Params(
            obstacle_height=jnp.asarray(
                curriculum.obstacle_height(mu, obstacle_height), jnp.float32
            ),
            termination_penalty=jnp.asarray(TERMINATION_PENALTY, jnp.float32),
            touch_ends=jnp.asarray(touch_ends == 1.0),
        )

    return Task(
        name="running_jump",
        description=f"Run up and jump over an obstacle the curriculum raises to "
        f"{obstacle_height:g} m.",
        scene="scene_obstacle.xml",
        episode_length=EPISODE_LENGTH,
        curriculum=CurriculumSpec(
            kind="environment-driven",
            quantity="obstacle height",
            unit="m",
            threshold=THRESHOLD,
            step=STEP,
            judged=(JUDGED, JUDGED_THRESHOLD),
            value=lambda mu: curriculum.obstacle_height(mu, obstacle_height),
        ),
        params=params,
        reward=functools.partial(reward, weights=weights),
        terminated=terminated,
        penalty=termination_penalty,
        init_memory=init_memory,
        update_memory=update_memory,
        success=success,
        command=command,
        episode_stats=episode_stats,
        contact_pairs=OBSTACLE_PAIRS + FOOT_FLOOR_PAIRS,
        place_mocap=place_obstacle,
        action_std_cap=(ACTION_STD_CAP, cap_from_mu(obstacle_height)),
    )


TASK = make()
