"""Double jump and the 2-D robot on the CPU: the planar model keeps y, roll and yaw at zero
and the mirrored legs equal; the step and platform heights follow mu; reward and
termination on hand-built states; the success detector on synthetic trajectories.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import hand_robot

from mjx_skills.env import Env, EnvConfig, observation_layout
from mjx_skills.robot import GO1_PLANAR, RobotIndex, RobotState, mirror_matrix
from mjx_skills.tasks import TASKS, double_jump, get_task, task_options

DJ = double_jump
DT = 0.01
N = len(DJ.CONTACT_PAIRS)
LEFT = [3, 4, 5, 9, 10, 11]  # FL_*, RL_*
RIGHT = [0, 1, 2, 6, 7, 8]  # FR_*, RR_*


def robot(**kw) -> RobotState:
    return hand_robot(n_contacts=N, **kw)


# --- the mirror --------------------------------------------------------------------------


def test_mirror_matrix_copies_the_right_legs_with_abduction_negated():
    m = mirror_matrix(GO1_PLANAR.joints)
    a = np.arange(1.0, 7.0)  # FR abd, hip, knee, RR abd, hip, knee
    offsets = m @ a
    np.testing.assert_allclose(offsets[RIGHT], a)
    np.testing.assert_allclose(offsets[LEFT], [-1.0, 2.0, 3.0, -4.0, 5.0, 6.0])


# --- curriculum and options ------------------------------------------------------------


@pytest.mark.parametrize(
    "mu, step, platform", [(0.0, 0.05, 0.10), (0.5, 0.15, 0.30), (1.0, 0.25, 0.50)]
)
def test_heights_follow_mu(mu, step, platform):
    p = DJ.TASK.params(jnp.float32(mu))
    assert float(p.step_height) == pytest.approx(step, abs=1e-6)
    assert float(p.platform_height) == pytest.approx(platform, abs=1e-6)
    pos, _ = DJ.place_boxes(p)
    tops = np.asarray(pos[:, 2]) + [DJ.STEP_HALF[2], DJ.PLATFORM_HALF[2]]
    np.testing.assert_allclose(tops, [step, platform], atol=1e-6)
    spec = DJ.TASK.curriculum
    assert float(spec.value(jnp.float32(mu))) == pytest.approx(platform, abs=1e-6)
    assert float(spec.also["step_height_m"](jnp.float32(mu))) == pytest.approx(step, abs=1e-6)


def test_target_heights_are_options():
    assert task_options("double_jump") == {"step_height": 0.25, "platform_height": 0.50}
    t = get_task("double_jump", {"platform_height": 0.6})
    assert float(t.params(jnp.float32(1.0)).platform_height) == pytest.approx(0.6)
    with pytest.raises(ValueError, match="step_height < platform_height"):
        get_task("double_jump", {"step_height": 0.6})
    assert TASKS["double_jump"].summary()["curriculum"] == (
        "environment-driven: platform height 0.1 -> 0.5 m"
    )


# --- reward, termination, success ------------------------------------------------------


def test_forward_velocity_and_termination():
    p = DJ.TASK.params(jnp.float32(1.0))
    _, t = DJ.TASK.reward(robot(vx=2.0), jnp.zeros(6), jnp.zeros(6), p, DJ.TASK.init_memory())
    assert float(t["forward_velocity"]) == pytest.approx(2.0 * DT)
    _, t = DJ.TASK.reward(robot(vx=-1.0), jnp.zeros(6), jnp.zeros(6), p, DJ.TASK.init_memory())
    assert float(t["forward_velocity"]) == pytest.approx(-1.0 * DT)
    assert not bool(DJ.TASK.terminated(robot(), p))
    for k in DJ.TRUNK_PAIRS:  # the trunk on the step, the platform or the floor
        assert bool(DJ.TASK.terminated(robot(contacts=[k]), p))
    assert not bool(DJ.TASK.terminated(robot(contacts=[1, 2, 3, 4]), p))  # feet on the step
    assert bool(DJ.TASK.terminated(robot(pitch=1.2), p))


PLATFORM_FEET = list(range(DJ.FEET_ON_PLATFORM.start, DJ.FEET_ON_PLATFORM.stop))


def play(states, mu=1.0, terminated_at_end=False):
    p = DJ.TASK.params(jnp.float32(mu))
    m = DJ.TASK.init_memory()
    for r in states:
        m = DJ.TASK.update_memory(m, r, p)
    return bool(DJ.TASK.success(m, states[-1], p, jnp.asarray(terminated_at_end))), m


def run_up(end_x=1.0):
    return [robot(x=x, vx=2.0) for x in np.linspace(0.0, end_x, 50)]


def test_standing_on_the_platform_counts():
    on_top = [robot(x=2.6, z=0.5 + 0.28, contacts=PLATFORM_FEET)] * 60
    ok, m = play(run_up() + on_top)
    assert ok and bool(m.feet_on_platform)


def test_what_does_not_count():
    on_top = [robot(x=2.6, z=0.78, contacts=PLATFORM_FEET)]
    assert not play(run_up() + on_top * 40)[0]  # 0.4 s
    assert not play(run_up() + [robot(x=1.6, z=0.25 + 0.28)] * 80)[0]  # stuck on the step
    assert not play(run_up() + on_top * 60, terminated_at_end=True)[0]
    lying = [robot(x=2.6, z=0.55, pitch=1.4, contacts=PLATFORM_FEET)] * 60  # on its nose
    assert not play(run_up() + lying)[0]


# --- the planar env --------------------------------------------------------------------


@pytest.fixture(scope="module")
def env():
    return Env(DJ.TASK, EnvConfig())


def test_planar_env_shapes(env):
    assert isinstance(env.index, RobotIndex) and env.index.planar
    assert env.action_size == 6
    assert env.layout == observation_layout("full", 2, planar=True, joints=6)
    assert env.observation_size == 2 + 6 + 6 + 2 + 2 + 1 + 6 + 2


def test_planar_robot_stays_in_the_plane_with_mirrored_legs(env):
    """Random actions for 1 s: y, roll and yaw stay zero (no such DoF), the left legs
    stay the mirror image of the right ones, and the physics stays finite."""
    step = jax.jit(env.step)
    state = jax.jit(env.reset)(jax.random.PRNGKey(3), jnp.float32(0.5))
    key = jax.random.PRNGKey(4)
    sign = np.array([-1, 1, 1, -1, 1, 1], np.float32)  # abduction mirrored
    for _ in range(100):
        key, k = jax.random.split(key)
        state, out = step(state, jax.random.uniform(k, (6,), minval=-1, maxval=1), jnp.float32(0.5))
        q = np.asarray(state.physics.qpos)
        assert q.shape == (15,) and np.all(np.isfinite(q))
        joints = q[3:]
        np.testing.assert_allclose(joints[LEFT], sign * joints[RIGHT], atol=2e-3)
    obs = np.asarray(state.obs)
    assert obs.shape == (env.observation_size,) and np.all(np.isfinite(obs))
