"""Locomotion task functions on hand-built `RobotState`s: reward terms, their weighting,
termination bounds, the success rule, the curriculum mapping and the task summary."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_skills.robot import RobotState, rotate_inverse
from mjx_skills.task import weighted_reward
from mjx_skills.tasks import get_task
from mjx_skills.tasks import locomotion as loco

GRAVITY = np.array([0.0, 0.0, -1.0], np.float32)


def axis_quat(axis: str, angle: float) -> np.ndarray:
    """Unit quaternion (wxyz) of a rotation by `angle` about world axis x, y or z."""
    q = np.zeros(4, np.float32)
    q[0] = np.cos(angle / 2)
    q[1 + "xyz".index(axis)] = np.sin(angle / 2)
    return q


def make_robot(
    *,
    trunk_pos=(0.0, 0.0, 0.28),
    quat=(1.0, 0.0, 0.0, 0.0),
    lin_vel=(0.0, 0.0, 0.0),
    joint_torque=None,
) -> RobotState:
    """A standing robot; gravity (and local velocity) follow from `quat`."""
    quat = jnp.asarray(quat, jnp.float32)
    lin_vel = jnp.asarray(lin_vel, jnp.float32)
    return RobotState(
        trunk_pos=jnp.asarray(trunk_pos, jnp.float32),
        trunk_quat=quat,
        trunk_lin_vel=lin_vel,
        trunk_lin_vel_local=rotate_inverse(quat, lin_vel),
        trunk_ang_vel=jnp.zeros(3),
        gravity=rotate_inverse(quat, jnp.asarray(GRAVITY)),
        joint_pos=jnp.zeros(12),
        joint_vel=jnp.zeros(12),
        joint_torque=jnp.zeros(12) if joint_torque is None else jnp.asarray(joint_torque),
    )


# --- reward terms ------------------------------------------------------------------------


@pytest.mark.parametrize("mu", [0.0, 0.5, 1.0])
def test_tracking_is_one_at_target_speed(mu):
    p = loco.params(jnp.float32(mu))
    r = loco.forward_velocity_tracking(make_robot(lin_vel=(p.target_speed, 0, 0)), p)
    assert float(r) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_tracking_is_exp_minus_one_at_one_sigma(sign):
    p = loco.params(jnp.float32(0.5))  # target 1.5 m/s
    vx = float(p.target_speed) + sign * loco.TRACKING_SIGMA
    r = loco.forward_velocity_tracking(make_robot(lin_vel=(vx, 0, 0)), p)
    assert float(r) == pytest.approx(np.exp(-1.0), rel=1e-5)


def test_tracking_decreases_away_from_target():
    p = loco.params(jnp.float32(0.5))
    target = float(p.target_speed)
    errors = np.linspace(0.0, 3.0, 13)
    for sign in (-1.0, 1.0):
        r = [
            float(loco.forward_velocity_tracking(make_robot(lin_vel=(target + sign * e, 0, 0)), p))
            for e in errors
        ]
        assert np.all(np.diff(r) < 0), (sign, r)
        assert 0.0 <= r[-1] < 1e-3


def test_tracking_uses_forward_velocity_only():
    p = loco.params(jnp.float32(0.0))
    r = loco.forward_velocity_tracking(make_robot(lin_vel=(p.target_speed, 0.7, -0.3)), p)
    assert float(r) == pytest.approx(1.0, abs=1e-6)


def test_joint_torque_l2():
    torque = np.arange(12, dtype=np.float32) - 5.5
    robot = make_robot(joint_torque=torque)
    assert float(loco.joint_torque_l2(robot)) == pytest.approx(float(np.sum(torque**2)))
    assert float(loco.joint_torque_l2(make_robot())) == 0.0


def test_action_rate_l2():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1, 1, (2, 12)).astype(np.float32)
    assert float(loco.action_rate_l2(jnp.asarray(a), jnp.asarray(b))) == pytest.approx(
        float(np.sum((a - b) ** 2)), rel=1e-6
    )
    assert float(loco.action_rate_l2(jnp.asarray(a), jnp.asarray(a))) == 0.0


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("angle", [0.0, 0.3, 1.2])
def test_orientation_l2_is_sin_squared_of_tilt(axis, angle):
    robot = make_robot(quat=axis_quat(axis, angle))
    g = np.asarray(robot.gravity)
    assert float(loco.orientation_l2(robot)) == pytest.approx(float(g[0] ** 2 + g[1] ** 2))
    assert float(loco.orientation_l2(robot)) == pytest.approx(np.sin(angle) ** 2, abs=1e-6)


def test_orientation_l2_ignores_yaw():
    assert float(loco.orientation_l2(make_robot(quat=axis_quat("z", 1.0)))) == pytest.approx(
        0.0, abs=1e-12
    )


# --- weighted total ----------------------------------------------------------------------


def test_reward_total_is_weighted_dt_scaled_sum():
    p = loco.params(jnp.float32(0.0))  # target 0.5
    torque = np.linspace(-20, 20, 12).astype(np.float32)
    robot = make_robot(quat=axis_quat("x", 0.4), lin_vel=(1.0, 0.0, 0.0), joint_torque=torque)
    action = jnp.full(12, 0.3)
    last_action = jnp.full(12, -0.2)
    total, parts = loco.reward(robot, action, last_action, p, loco.init_memory())

    terms = {
        "forward_velocity_tracking": np.exp(-((1.0 - 0.5) ** 2) / loco.TRACKING_SIGMA**2),
        "joint_torque_l2": float(np.sum(torque.astype(np.float64) ** 2)),
        "action_rate_l2": 12 * 0.5**2,
        "orientation_l2": np.sin(0.4) ** 2,
    }
    assert set(parts) == set(loco.WEIGHTS) == set(terms)
    for k, t in terms.items():
        assert float(parts[k]) == pytest.approx(loco.WEIGHTS[k] * t * 0.01, rel=1e-5), k
    assert float(total) == pytest.approx(
        sum(loco.WEIGHTS[k] * t * 0.01 for k, t in terms.items()), rel=1e-5
    )
    assert float(total) == pytest.approx(sum(float(v) for v in parts.values()), rel=1e-6)
    # Signs: tracking is a bonus, the rest are penalties.
    assert loco.WEIGHTS["forward_velocity_tracking"] > 0
    assert float(parts["forward_velocity_tracking"]) > 0
    for k in ("joint_torque_l2", "action_rate_l2", "orientation_l2"):
        assert loco.WEIGHTS[k] < 0
        assert float(parts[k]) < 0, k


def test_perfect_step_reward_is_dt():
    """Level, on target, no torque or action change: the step earns exactly 1 * dt."""
    p = loco.params(jnp.float32(0.25))
    total, parts = loco.reward(
        make_robot(lin_vel=(p.target_speed, 0, 0)),
        jnp.zeros(12),
        jnp.zeros(12),
        p,
        loco.init_memory(),
    )
    assert float(total) == pytest.approx(0.01, rel=1e-6)
    for k in ("joint_torque_l2", "action_rate_l2", "orientation_l2"):
        assert float(parts[k]) == 0.0


@pytest.mark.parametrize(
    "terms",
    [
        {"a": 1.0},  # missing
        {"a": 1.0, "b": 1.0, "c": 1.0},  # extra
        {"a": 1.0, "x": 1.0},  # renamed
    ],
)
def test_weighted_reward_rejects_mismatched_names(terms):
    with pytest.raises(ValueError, match="differ"):
        weighted_reward({k: jnp.float32(v) for k, v in terms.items()}, {"a": 1.0, "b": -1.0}, 0.01)


def test_weighted_reward_drops_zero_weights():
    total, parts = weighted_reward(
        {"a": jnp.float32(2.0), "b": jnp.float32(5.0)}, {"a": 0.5, "b": 0.0}, 0.1
    )
    assert set(parts) == {"a"}
    assert float(total) == pytest.approx(0.1)


# --- termination -------------------------------------------------------------------------


def test_not_terminated_standing():
    assert not bool(loco.terminated(make_robot(), loco.params(jnp.float32(0.0))))


@pytest.mark.parametrize("dz, expected", [(1e-3, False), (-1e-3, True)])
def test_terminated_by_trunk_height(dz, expected):
    robot = make_robot(trunk_pos=(0.0, 0.0, loco.MIN_TRUNK_HEIGHT + dz))
    assert bool(loco.terminated(robot, loco.params(jnp.float32(0.0)))) is expected


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("sign", [-1.0, 1.0])
@pytest.mark.parametrize("dtilt, expected", [(-0.01, False), (0.01, True)])
def test_terminated_by_tilt(axis, sign, dtilt, expected):
    robot = make_robot(quat=axis_quat(axis, sign * (loco.MAX_TILT + dtilt)))
    assert bool(loco.terminated(robot, loco.params(jnp.float32(0.0)))) is expected


def test_yaw_does_not_terminate():
    robot = make_robot(quat=axis_quat("z", 3.0))
    assert not bool(loco.terminated(robot, loco.params(jnp.float32(0.0))))


def test_termination_penalty_is_positive():
    # The env subtracts it: a positive penalty makes falling cost return.
    assert float(loco.params(jnp.float32(0.0)).termination_penalty) > 0


# --- success -----------------------------------------------------------------------------


@functools.partial(jax.jit, static_argnames="length")
def _play(vx, mu, length=loco.EPISODE_LENGTH):
    """Feed `length` robot states with forward speed vx[t] through update_memory."""
    p = loco.params(mu)

    def body(m, v):
        robot = make_robot(lin_vel=jnp.stack([v, 0.0, 0.0]))
        return loco.update_memory(m, robot, p), None

    memory, _ = jax.lax.scan(body, loco.init_memory(), vx[:length])
    return memory, p


def _success(vx, mu=0.5, terminated=False, length=loco.EPISODE_LENGTH):
    memory, p = _play(jnp.asarray(vx, jnp.float32), jnp.float32(mu), length=length)
    return memory, bool(loco.success(memory, make_robot(), p, jnp.asarray(terminated)))


def _speeds(target, error_settle=0.0, error_after=0.0):
    vx = np.full(loco.EPISODE_LENGTH, target + error_after, np.float32)
    vx[: loco.SETTLE_STEPS] = target + error_settle
    return vx


def test_success_on_target():
    target = float(loco.params(jnp.float32(0.5)).target_speed)
    memory, ok = _success(_speeds(target))
    assert int(memory.steps) == loco.EPISODE_LENGTH
    assert float(memory.error_sum) == pytest.approx(0.0, abs=1e-4)
    assert ok


def test_success_memory_counts_only_after_settling():
    target = float(loco.params(jnp.float32(0.5)).target_speed)
    memory, ok = _success(_speeds(target, error_settle=-1.5, error_after=0.1))
    assert float(memory.error_sum) == pytest.approx(
        0.1 * (loco.EPISODE_LENGTH - loco.SETTLE_STEPS), rel=1e-3
    )
    assert ok  # standing still during the first second does not count


@pytest.mark.parametrize(
    "error, expected",
    [(loco.SUCCESS_TOLERANCE - 0.02, True), (loco.SUCCESS_TOLERANCE + 0.02, False), (1.0, False)],
)
def test_success_tolerance(error, expected):
    target = float(loco.params(jnp.float32(0.5)).target_speed)
    _, ok = _success(_speeds(target, error_after=-error))
    assert ok is expected


def test_no_success_when_terminated():
    target = float(loco.params(jnp.float32(0.5)).target_speed)
    _, ok = _success(_speeds(target), terminated=True)
    assert not ok


def test_no_success_before_settling():
    target = float(loco.params(jnp.float32(0.5)).target_speed)
    _, ok = _success(_speeds(target), length=loco.SETTLE_STEPS)
    assert not ok


# --- params and summary ------------------------------------------------------------------


@pytest.mark.parametrize("mu, speed", [(0.0, 0.5), (0.5, 1.5), (1.0, 2.5)])
def test_params_target_speed(mu, speed):
    p = loco.params(jnp.float32(mu))
    assert float(p.target_speed) == pytest.approx(speed)
    assert p.target_speed.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(loco.command(p)), [speed], rtol=1e-6)


def test_params_per_env_mu():
    p = loco.params(jnp.array([0.0, 0.25, 0.5, 1.0], jnp.float32))
    np.testing.assert_allclose(np.asarray(p.target_speed), [0.5, 1.0, 1.5, 2.5], rtol=1e-6)


def test_task_summary():
    task = get_task("locomotion")
    assert task is loco.TASK
    s = task.summary()
    assert s == {
        "name": "locomotion",
        "description": loco.TASK.description,
        "curriculum": "task-driven: target speed 0.5 -> 2.5 m/s",
        "scene": "scene_flat.xml",
        "episode_length": 500,
        "threshold": loco.THRESHOLD,
        "curriculum_metric": "return",
        "curriculum_threshold": loco.THRESHOLD,
        "step": loco.STEP,
        "curriculum_window": 1.0,
        "curriculum_metrics": ["return", "success"],
        "action_scale": 0.5,
        "action_std_cap": None,
    }
    assert isinstance(s["description"], str) and s["description"]
    assert task.curriculum.value(0.0) == pytest.approx(0.5)


def test_unknown_task():
    with pytest.raises(ValueError, match="unknown task"):
        get_task("no_such_task")
