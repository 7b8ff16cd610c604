"""Backflip and barrel roll on hand-built states: reward signs, the trunk-contact
termination, the termination-penalty curriculum and the success detector on synthetic
trajectories (a full flip counts; a half flip, or a flip that ends on the back, does not).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_skills.robot import RobotState, rotate_inverse
from mjx_skills.tasks import TASKS, backflip, barrel_roll, rotation

DT = 0.01


def quat(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4, np.float32)
    q[0], q[1 + axis] = np.cos(angle / 2), np.sin(angle / 2)
    return q


FEET_DOWN = (0, 1, 2, 3)  # the foot-floor pairs of rotation.FLOOR_PAIRS


def robot(z=0.25, q=(1.0, 0.0, 0.0, 0.0), ang_vel=(0.0, 0.0, 0.0), contacts=()) -> RobotState:
    q = jnp.asarray(q, jnp.float32)
    c = np.zeros(len(rotation.FLOOR_PAIRS), np.float32)
    c[list(contacts)] = 1.0
    return RobotState(
        trunk_pos=jnp.asarray([0.0, 0.0, z], jnp.float32),
        trunk_quat=q,
        trunk_lin_vel=jnp.zeros(3),
        trunk_lin_vel_local=jnp.zeros(3),
        trunk_ang_vel=jnp.asarray(ang_vel, jnp.float32),
        gravity=rotate_inverse(q, jnp.asarray([0.0, 0.0, -1.0])),
        joint_pos=jnp.zeros(12),
        joint_vel=jnp.zeros(12),
        joint_torque=jnp.zeros(12),
        contacts=jnp.asarray(c),
    )


def terms(task, r, memory=None):
    p = task.params(jnp.float32(0.0))
    memory = task.init_memory() if memory is None else memory
    total, parts = task.reward(r, jnp.zeros(12), jnp.zeros(12), p, memory)
    return float(total), {k: float(v) for k, v in parts.items()}


def test_registered():
    assert {"backflip", "barrel_roll"} <= set(TASKS)
    for name in ("backflip", "barrel_roll"):
        s = TASKS[name].summary()
        assert s["curriculum"] == "task-driven: termination penalty 0 -> 10 weight"


def test_backward_pitch_earns_backflip_reward():
    total, parts = terms(backflip.TASK, robot(ang_vel=(0.0, -8.0, 0.0)))
    assert parts["rotation_rate"] == pytest.approx(8.0 * DT)
    assert total == pytest.approx(8.0 * DT)


def test_forward_pitch_earns_nothing():
    total, parts = terms(backflip.TASK, robot(ang_vel=(0.0, 8.0, 0.0)))
    assert parts["rotation_rate"] == 0.0 and total == 0.0


def test_rotation_rate_is_clipped_and_stops_after_a_full_turn():
    _, parts = terms(backflip.TASK, robot(ang_vel=(0.0, -100.0, 0.0)))
    assert parts["rotation_rate"] == pytest.approx(15.0 * DT)
    turned = jnp.float32(2 * math.pi + 0.1)
    done = backflip.TASK.init_memory().replace(rotation=turned, max_rotation=turned)
    _, parts = terms(backflip.TASK, robot(ang_vel=(0.0, -8.0, 0.0)), done)
    assert parts["rotation_rate"] == 0.0


def test_rotation_pays_only_progress_beyond_the_furthest_so_far():
    """A swing back and forth re-covers old ground: no reward until it passes its furthest
    (the loophole a CPU-trained barrel roll found: rocking past R_bar)."""

    def paid(rotation, furthest, rate=8.0):
        m = barrel_roll.TASK.init_memory().replace(
            rotation=jnp.float32(rotation), max_rotation=jnp.float32(furthest)
        )
        return terms(barrel_roll.TASK, robot(ang_vel=(rate, 0.0, 0.0)), m)[1]["rotation_rate"]

    assert paid(0.3, 0.8) == 0.0  # swinging back towards the furthest point
    assert paid(0.78, 0.8) == pytest.approx(0.06, abs=1e-5)  # 8 rad/s x 10 ms, 2 cm of it old
    assert paid(0.8, 0.8) == pytest.approx(8.0 * DT)  # at the front: the whole step is new
    assert paid(2 * math.pi - 0.02, 2 * math.pi - 0.02) == pytest.approx(0.02, abs=1e-5)


def test_rolling_sideways_is_penalised_in_backflip():
    total, parts = terms(backflip.TASK, robot(ang_vel=(6.0, 0.0, 0.0)))
    assert parts["off_axis_rate_l2"] == pytest.approx(-0.05 * 36.0 * DT)
    assert total < 0.0


def test_off_axis_penalty_is_bounded():
    """A jittering env at a huge (finite) rate costs as much as one at `max_rate`."""
    _, parts = terms(backflip.TASK, robot(ang_vel=(-100.0, 0.0, 0.0)))
    assert parts["off_axis_rate_l2"] == pytest.approx(-0.05 * 15.0**2 * DT)


def after(rotation_done: float, airborne: float):
    return backflip.TASK.init_memory().replace(
        rotation=jnp.float32(rotation_done),
        max_rotation=jnp.float32(rotation_done),
        airborne_rotation=jnp.float32(airborne),
    )


def test_upright_after_a_flip_pays_and_tilt_pays_less():
    flip = after(2 * math.pi + 0.05, 5.0)
    _, upright = terms(backflip.TASK, robot(contacts=FEET_DOWN), flip)
    assert upright["upright_after_turn"] == pytest.approx(2.0 * DT)
    _, tilted = terms(backflip.TASK, robot(q=quat(1, math.radians(40)), contacts=FEET_DOWN), flip)
    kernel = 2.0 ** (-(1 - math.cos(math.radians(40))) / (1 - math.cos(math.radians(20))))
    assert tilted["upright_after_turn"] == pytest.approx(2.0 * DT * kernel, rel=1e-4)
    assert kernel < 0.1
    _, half = terms(backflip.TASK, robot(q=quat(0, math.radians(20)), contacts=FEET_DOWN), flip)
    assert half["upright_after_turn"] == pytest.approx(0.5 * 2.0 * DT, rel=1e-4)
    _, back = terms(backflip.TASK, robot(q=quat(1, math.pi), contacts=FEET_DOWN), flip)
    assert back["upright_after_turn"] == pytest.approx(0.0, abs=1e-9)  # upside down


def test_upright_pays_nothing_before_the_turn_or_after_a_tumble():
    for memory in (after(math.pi, math.pi), after(2 * math.pi + 0.05, 0.5)):
        _, parts = terms(backflip.TASK, robot(contacts=FEET_DOWN), memory)
        assert parts["upright_after_turn"] == 0.0


def test_barrel_roll_rewards_roll_and_penalises_pitch():
    _, parts = terms(barrel_roll.TASK, robot(ang_vel=(8.0, 0.0, 0.0)))
    assert parts["rotation_rate"] == pytest.approx(8.0 * DT)
    total, parts = terms(barrel_roll.TASK, robot(ang_vel=(0.0, -8.0, 0.0)))
    assert parts["rotation_rate"] == 0.0
    assert parts["off_axis_rate_l2"] == pytest.approx(-0.1 * 64.0 * DT) and total < 0.0


@pytest.mark.parametrize("task, weight", [(backflip.TASK, -0.05), (barrel_roll.TASK, -0.1)])
def test_flips_penalise_yaw_so_the_heading_stays(task, weight):
    """A flip turns about one axis: a twist about the trunk's z axis costs, and adds to the
    other off-axis rate (a CPU barrel roll penalised for pitch alone landed ~76 deg off)."""
    _, parts = terms(task, robot(ang_vel=(0.0, 0.0, 3.0)))
    assert parts["off_axis_rate_l2"] == pytest.approx(weight * 9.0 * DT)
    other = (6.0, 0.0, 3.0) if task is backflip.TASK else (0.0, 6.0, 3.0)
    _, parts = terms(task, robot(ang_vel=other))
    assert parts["off_axis_rate_l2"] == pytest.approx(weight * 45.0 * DT)


@pytest.mark.parametrize(
    "z, q, clearance",
    [
        (0.25, quat(0, 0.0), 0.25 - 0.057),  # level
        (0.25, quat(0, math.pi), 0.25 - 0.057),  # upside down
        (0.25, quat(1, math.pi / 2), 0.25 - 0.125),  # nose straight up
        (0.25, quat(0, math.pi / 2), 0.25 - 0.04),  # on its side
    ],
)
def test_trunk_clearance(z, q, clearance):
    assert float(rotation.trunk_clearance(robot(z, q))) == pytest.approx(clearance, abs=1e-5)


def test_trunk_touching_the_ground_terminates():
    p = backflip.TASK.params(jnp.float32(0.0))
    assert not bool(backflip.TASK.terminated(robot(0.06, quat(0, math.pi)), p))
    assert bool(backflip.TASK.terminated(robot(0.05, quat(0, math.pi)), p))
    assert bool(backflip.TASK.terminated(robot(0.12, quat(1, math.pi / 2)), p))


def test_termination_penalty_follows_mu():
    for mu, penalty in ((0.0, 0.0), (0.5, 5.0), (1.0, 10.0)):
        p = backflip.TASK.params(jnp.float32(mu))
        assert float(p.termination_penalty) == pytest.approx(penalty)


def trajectory(
    axis: int,
    direction: float,
    turn: float,
    land_upright: bool,
    hold: int = 60,
    grounded: tuple[int, ...] = (),
):
    """Robot states of a flip: rotate by `turn` rad over 50 steps (in the air, or with the
    `grounded` pairs touching: a tumble), then `hold` steps at the final orientation (on
    the feet if `land_upright`, else on the back)."""
    steps = 50
    rate = direction * turn / (steps * DT)
    states = [
        robot(
            0.4,
            quat(axis, direction * turn * (i + 1) / steps),
            ang_vel=_w(axis, rate),
            contacts=grounded,
        )
        for i in range(steps)
    ]
    final = quat(axis, direction * turn) if land_upright else quat(axis, math.pi)
    states += [robot(0.25, final, contacts=FEET_DOWN) for _ in range(hold)]
    return jax.tree.map(lambda *x: jnp.stack(x), *states)


def _w(axis, rate):
    w = [0.0, 0.0, 0.0]
    w[axis] = rate
    return tuple(w)


def play(task, states):
    p = task.params(jnp.float32(1.0))

    def body(m, r):
        m = task.update_memory(m, r, p)
        return m, task.terminated(r, p)

    m, term = jax.lax.scan(body, task.init_memory(), states)
    last = jax.tree.map(lambda x: x[-1], states)
    return m, bool(task.success(m, last, p, term[-1]))


def test_full_backflip_counts():
    m, ok = play(backflip.TASK, trajectory(1, -1.0, 2 * math.pi, land_upright=True))
    assert float(m.max_rotation) == pytest.approx(2 * math.pi, rel=1e-4) and ok


def overshoot_settled(task, axis: int, direction: float, hold: int = 60):
    """A flip that overshoots 2 pi by 0.6 rad in the air, then (on its feet) turns back
    0.68 rad over 20 steps and stands level: its running total ends 0.08 short of 2 pi."""
    air = trajectory(axis, direction, 2 * math.pi + 0.6, land_upright=True, hold=0)
    back_rate = -direction * 0.68 / (20 * DT)
    settle = [
        robot(0.25, quat(axis, direction * (0.6 - 0.034 * (i + 1))), _w(axis, back_rate), FEET_DOWN)
        for i in range(20)
    ]
    stand = [robot(0.25, quat(axis, -direction * 0.08), contacts=FEET_DOWN)] * hold
    rest = jax.tree.map(lambda *x: jnp.stack(x), *settle, *stand)
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), air, rest)


@pytest.mark.parametrize(
    "task, axis, direction", [(backflip.TASK, 1, -1.0), (barrel_roll.TASK, 0, 1.0)]
)
def test_a_flip_that_overshoots_and_settles_back_level_counts(task, axis, direction):
    """The landing pitches (or rolls) an overshoot back: the running total ends short of
    2 pi, the robot stands level, and that is a flip landed."""
    m, ok = play(task, overshoot_settled(task, axis, direction))
    assert float(m.rotation) == pytest.approx(2 * math.pi - 0.08, abs=1e-3)
    assert ok
    _, ok = play(task, overshoot_settled(task, axis, direction, hold=30))
    assert not ok  # 0.3 s on the feet is still too short


def test_half_flip_does_not_count():
    _, ok = play(backflip.TASK, trajectory(1, -1.0, math.pi, land_upright=False))
    assert not ok


def test_flip_ending_on_the_back_does_not_count():
    m, ok = play(backflip.TASK, trajectory(1, -1.0, 2 * math.pi, land_upright=False))
    assert float(m.max_rotation) >= 2 * math.pi - 1e-3 and not ok


def test_short_landing_does_not_count():
    _, ok = play(backflip.TASK, trajectory(1, -1.0, 2 * math.pi, True, hold=30))
    assert not ok


def test_full_barrel_roll_counts_and_a_backflip_does_not():
    _, ok = play(barrel_roll.TASK, trajectory(0, 1.0, 2 * math.pi, land_upright=True))
    assert ok
    _, ok = play(barrel_roll.TASK, trajectory(1, -1.0, 2 * math.pi, land_upright=True))
    assert not ok


def test_heading_change_is_read_at_the_end_of_the_episode():
    """A roll landed facing 30 deg off its start reports 30 (as `episode/heading_change_deg`);
    one landed straight, ~0."""
    states = trajectory(0, 1.0, 2 * math.pi, land_upright=True)
    m, _ = play(barrel_roll.TASK, states)
    assert float(barrel_roll.TASK.episode_stats(m)["heading_change_deg"]) < 0.01
    turned = states.replace(trunk_quat=states.trunk_quat.at[-1].set(quat(2, math.radians(-30))))
    m, _ = play(barrel_roll.TASK, turned)
    stats = barrel_roll.TASK.episode_stats(m)
    assert float(stats["heading_change_deg"]) == pytest.approx(30.0, abs=1e-3)


def test_a_tumble_over_the_legs_is_no_flip():
    """A full turn with a foot or a calf on the floor throughout, landed: not a flip."""
    for grounded in (FEET_DOWN[:1], (6,)):  # a front foot; a rear calf
        m, ok = play(backflip.TASK, trajectory(1, -1.0, 2 * math.pi, True, grounded=grounded))
        assert float(m.max_rotation) >= 2 * math.pi - 1e-3
        assert float(m.airborne_rotation) == 0.0 and not ok


@pytest.mark.parametrize(
    "task, axis, direction, share",
    [
        (backflip.TASK, 1, -1.0, backflip.GROUND_SHARE),
        (barrel_roll.TASK, 0, 1.0, rotation.GROUND_SHARE),
    ],
)
def test_rotation_on_the_ground_pays_the_task_share(task, axis, direction, share):
    spin = _w(axis, direction * 8.0)
    _, air = terms(task, robot(ang_vel=spin))
    _, ground = terms(task, robot(ang_vel=spin, contacts=FEET_DOWN[2:]))
    assert air["rotation_rate"] == pytest.approx(8.0 * DT)
    assert ground["rotation_rate"] == pytest.approx(share * 8.0 * DT)


def episode_return(task, states) -> float:
    """The summed reward of a state sequence, memory updated after each reward as env.py
    does, at mu = 0 (no termination penalty)."""
    p = task.params(jnp.float32(0.0))

    def body(m, r):
        total, _ = task.reward(r, jnp.zeros(12), jnp.zeros(12), p, m)
        return task.update_memory(m, r, p), total

    _, rewards = jax.lax.scan(body, task.init_memory(), states)
    return float(jnp.sum(rewards))


def backward_turn(airborne_steps: int, steps: int = 50, hold: int = 150):
    """A full backward turn over `steps`, the rear feet down for all but the last
    `airborne_steps` of it, then `hold` steps on the feet, level."""
    rate = -2 * math.pi / (steps * DT)
    states = [
        robot(
            0.4,
            quat(1, -2 * math.pi * (i + 1) / steps),
            ang_vel=(0.0, rate, 0.0),
            contacts=() if i >= steps - airborne_steps else FEET_DOWN[2:],
        )
        for i in range(steps)
    ]
    states += [robot(0.25, quat(1, 0.0), contacts=FEET_DOWN) for _ in range(hold)]
    return jax.tree.map(lambda *x: jnp.stack(x), *states)


def test_only_a_flip_passes_the_backflip_r_bar():
    """A back walkover with just under half its turn in flight (24 of 50 steps: 3.02 rad)
    is no flip, and its return stays below R_bar (at a ground share of 1/2 it earned 4.65,
    above it); the same turn with 26 steps in flight is a flip and passes."""
    below = backward_turn(airborne_steps=24)
    m, ok = play(backflip.TASK, below)
    assert float(m.airborne_rotation) < rotation.AIRBORNE_TURN and not ok
    assert episode_return(backflip.TASK, below) == pytest.approx(3.02 + 0.25 * 3.27, abs=0.02)
    assert episode_return(backflip.TASK, below) < backflip.THRESHOLD
    flip = backward_turn(airborne_steps=26)
    m, ok = play(backflip.TASK, flip)
    assert float(m.airborne_rotation) >= rotation.AIRBORNE_TURN and ok
    assert episode_return(backflip.TASK, flip) > backflip.THRESHOLD


def test_flips_read_the_floor_contacts_of_feet_and_calves():
    from mjx_skills.env import load_model

    model = load_model(backflip.TASK.scene)
    for name in rotation.FLOOR_PAIRS:
        model.pair(name)  # raises KeyError if the scene lacks it
    assert backflip.TASK.contact_pairs == barrel_roll.TASK.contact_pairs == rotation.FLOOR_PAIRS
