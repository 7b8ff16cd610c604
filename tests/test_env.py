"""The physics env (mjx_skills/env.py): jerk filter, observation layout, reset/step shapes,
action clipping, divergence handling, auto-reset at time-out, the mu an episode reports,
and the frame conversion the IMU reading relies on.

Every env test shares one compiled `jit(env.step_batch)` on N envs (conftest.py).
"""

import dataclasses
import types

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_skills.env import (
    ENV_AXIS,
    Env,
    EnvConfig,
    butterworth2,
    filter_rest_state,
    filter_step,
    observation_layout,
    observe,
    touching_warp,
)
from mjx_skills.robot import RobotState, robot_state, rotate, rotate_inverse
from mjx_skills.tasks import get_task
from mjx_skills.tasks import locomotion as loco

N = 3  # envs in the shared batch
FS = 100.0  # control rate, Hz


def mus(x: float) -> jax.Array:
    return jnp.full((N,), x, jnp.float32)


def zero_action() -> jax.Array:
    return jnp.zeros((N, 12), jnp.float32)


@pytest.fixture(scope="module")
def reset_state(env_reset):
    """N envs freshly reset at mu = 0.3."""
    return env_reset(jax.random.split(jax.random.key(0), N), mus(0.3))


@pytest.fixture(scope="module")
def stepped(env_step, reset_state):
    """One zero-action step from the reset state, at curriculum mu = 0.3."""
    return env_step(reset_state, zero_action(), mus(0.3))


def slices(layout):
    out, i = {}, 0
    for name, n in layout:
        out[name] = slice(i, i + n)
        i += n
    return out


# --- low-pass filter ---------------------------------------------------------------------


def _filter_response(freq_hz: float, n: int = 400, amplitude: float = 1.0) -> np.ndarray:
    b, a = butterworth2(5.0, FS)
    x = amplitude * np.sin(2 * np.pi * freq_hz * np.arange(n) / FS).astype(np.float32)

    def body(z, xi):
        z, y = filter_step(b, a, z, xi)
        return z, y

    _, y = jax.lax.scan(body, jnp.zeros(2), jnp.asarray(x))
    return np.asarray(y)


def _amplitude(y: np.ndarray, freq_hz: float) -> float:
    """Least-squares amplitude of the `freq_hz` sinusoid in the last 200 samples."""
    t = np.arange(len(y))[-200:] / FS
    basis = np.stack([np.sin(2 * np.pi * freq_hz * t), np.cos(2 * np.pi * freq_hz * t)], 1)
    coef, *_ = np.linalg.lstsq(basis, y[-200:], rcond=None)
    return float(np.hypot(*coef))


def test_butterworth_coefficients():
    b, a = butterworth2(5.0, FS)
    assert b.dtype == a.dtype == np.float32 and b.shape == a.shape == (3,)
    assert a[0] == 1.0
    assert float(b.sum()) == pytest.approx(float(a.sum()), rel=1e-5)  # DC gain 1
    assert np.all(np.abs(np.roots(a)) < 1.0)  # stable


def test_filter_attenuates_20hz():
    y = _filter_response(20.0)
    assert _amplitude(y, 20.0) < 0.15
    assert np.abs(y[-200:]).max() < 0.15


def test_filter_passes_1hz():
    assert _amplitude(_filter_response(1.0), 1.0) > 0.9


def test_filter_cutoff_is_minus_3db():
    assert _amplitude(_filter_response(5.0), 5.0) == pytest.approx(1 / np.sqrt(2), rel=0.02)


def test_filter_dc_gain_is_one():
    b, a = butterworth2(5.0, FS)
    x = jnp.asarray([0.7, -1.8, 0.1], jnp.float32)
    z = jnp.zeros((2, 3))
    for _ in range(200):
        z, y = filter_step(b, a, z, x)
    np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-5)


def test_filter_rest_state_is_a_fixed_point():
    b, a = butterworth2(5.0, FS)
    x = jnp.asarray(np.linspace(-2.0, 2.0, 12), jnp.float32)
    z0 = filter_rest_state(b, a, x)
    assert z0.shape == (2, 12)
    z, y = z0, None
    for _ in range(5):
        z, y = filter_step(b, a, z, x)
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(np.asarray(z), np.asarray(z0), rtol=1e-6, atol=1e-6)


# --- observation -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def random_robot():
    rng = np.random.default_rng(1)
    r = lambda *s: jnp.asarray(rng.normal(size=s), jnp.float32)  # noqa: E731
    return RobotState(
        trunk_pos=r(3),
        trunk_quat=r(4),
        trunk_lin_vel=r(3),
        trunk_lin_vel_local=r(3),
        trunk_ang_vel=r(3),
        gravity=r(3),
        joint_pos=r(12),
        joint_vel=r(12),
        joint_torque=r(12),
    )


def test_layout_sizes_sum_to_observation_size(locomotion_env):
    env = locomotion_env
    assert sum(n for _, n in env.layout) == env.observation_size
    assert env.layout == observation_layout("full", env.command_size)
    assert env.command_size == 1 and env.action_size == 12
    full = sum(n for _, n in observation_layout("full", 1))
    reduced = sum(n for _, n in observation_layout("reduced", 1))
    assert full - reduced == 3
    assert env.observation_size == full == 49


def test_observe_slices_match_layout(locomotion_env, random_robot):
    home = jnp.asarray(locomotion_env.index.home_qpos[locomotion_env.index.qpos_joints])
    last_action = jnp.linspace(-1, 1, 12)
    command = jnp.asarray([1.3])
    robot = random_robot
    expected = {
        "gravity": robot.gravity,
        "joint_pos": robot.joint_pos - home,
        "joint_vel": robot.joint_vel,
        "trunk_pos": robot.trunk_pos,
        "trunk_lin_vel": robot.trunk_lin_vel_local,
        "trunk_ang_vel": robot.trunk_ang_vel,
        "last_action": last_action,
        "command": command,
    }
    for variant in ("full", "reduced"):
        obs = observe(robot, home, last_action, command, variant)
        layout = observation_layout(variant, 1)
        assert obs.shape == (sum(n for _, n in layout),)
        for name, sl in slices(layout).items():
            np.testing.assert_array_equal(np.asarray(obs[sl]), np.asarray(expected[name]), name)


def test_full_minus_trunk_pos_is_reduced(random_robot):
    home, last_action, command = jnp.zeros(12), jnp.ones(12), jnp.asarray([0.5])
    full = np.asarray(observe(random_robot, home, last_action, command, "full"))
    reduced = np.asarray(observe(random_robot, home, last_action, command, "reduced"))
    sl = slices(observation_layout("full", 1))["trunk_pos"]
    np.testing.assert_array_equal(full[sl], np.asarray(random_robot.trunk_pos))
    np.testing.assert_array_equal(np.delete(full, np.arange(sl.start, sl.stop)), reduced)


def test_reduced_env_observation_size():
    env = Env(get_task("locomotion"), EnvConfig(obs="reduced"))
    assert env.observation_size == 46
    assert [n for n, _ in env.layout] == [n for n, _ in observation_layout("reduced", 1)]


# --- reset / step ------------------------------------------------------------------------


def test_reset_shapes_and_values(locomotion_env, reset_state):
    env, s = locomotion_env, reset_state
    assert s.obs.shape == (N, env.observation_size) and s.obs.dtype == jnp.float32
    assert np.isfinite(np.asarray(s.obs)).all()
    assert s.steps.dtype == jnp.int32 and np.all(np.asarray(s.steps) == 0)
    assert s.filter.shape == (N, 2, 12)
    assert s.last_action.shape == (N, 12) and not np.asarray(s.last_action).any()
    np.testing.assert_array_equal(np.asarray(s.mu), np.full(N, 0.3, np.float32))
    np.testing.assert_array_equal(np.asarray(s.episode_return), np.zeros(N, np.float32))
    # Near the home pose, with per-env noise.
    qpos = np.asarray(s.physics.qpos)
    home = env.index.home_qpos
    joints = env.index.qpos_joints
    assert np.abs(qpos[:, joints] - home[joints]).max() <= env.config.init_joint_noise + 1e-6
    np.testing.assert_allclose(qpos[:, :7], np.tile(home[:7], (N, 1)), atol=1e-6)
    assert np.abs(np.asarray(s.physics.qvel)).max() <= env.config.init_vel_noise + 1e-6
    assert not np.allclose(qpos[0], qpos[1])  # the keys differ
    # The command slice is the target speed at mu 0.3.
    sl = slices(env.layout)
    np.testing.assert_allclose(np.asarray(s.obs[:, sl["command"]]), 1.1, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(s.obs[:, sl["gravity"]]), [[0, 0, -1]] * N, atol=1e-6)


def test_step_shapes_and_dtypes(locomotion_env, stepped):
    env = locomotion_env
    s, out = stepped
    assert s.obs.shape == (N, env.observation_size) and s.obs.dtype == jnp.float32
    assert out.reward.shape == (N,) and out.reward.dtype == jnp.float32
    for name in ("done", "terminated", "truncated", "diverged", "success"):
        x = getattr(out, name)
        assert x.shape == (N,) and x.dtype == jnp.bool_, name
    assert s.steps.dtype == jnp.int32 and out.episode_length.dtype == jnp.int32
    assert out.episode_mu.dtype == jnp.float32
    assert set(out.terms) == set(loco.WEIGHTS)
    for k, v in out.terms.items():
        assert v.shape == (N,), k
    np.testing.assert_allclose(
        np.asarray(out.reward), np.asarray(sum(out.terms.values())), rtol=1e-5, atol=1e-7
    )


def test_step_from_home_stays_standing(locomotion_env, reset_state, stepped):
    s, out = stepped
    assert np.isfinite(np.asarray(s.obs)).all()
    assert not np.asarray(out.done).any() and not np.asarray(out.diverged).any()
    np.testing.assert_array_equal(np.asarray(s.steps), np.ones(N, np.int32))
    z = np.asarray(s.physics.qpos[:, 2])
    assert np.abs(z - locomotion_env.index.home_qpos[2]).max() < 0.03
    # Standing still at mu 0.3 (target 1.1 m/s): small positive reward, no termination.
    r = np.asarray(out.reward)
    assert np.all(r > 0) and np.all(r < 0.01)
    np.testing.assert_allclose(np.asarray(s.episode_return), r)


def test_step_state_feeds_back_without_recompiling(env_step, stepped):
    s, _ = stepped
    before = env_step._cache_size()
    s2, out2 = env_step(s, zero_action(), mus(0.3))
    assert env_step._cache_size() == before
    np.testing.assert_array_equal(np.asarray(s2.steps), np.full(N, 2, np.int32))


def test_joint_targets_clip_to_ranges():
    env = Env(get_task("locomotion"), EnvConfig(action_scale=3.0))  # reaches past the ranges
    idx = env.index
    home = idx.home_qpos[idx.qpos_joints]
    for sign in (-1.0, 1.0):
        t = np.asarray(env.joint_targets(jnp.full(12, 5.0 * sign)))
        assert np.all(t >= idx.joint_low) and np.all(t <= idx.joint_high)
        np.testing.assert_allclose(t, np.clip(home + sign * 3.0, idx.joint_low, idx.joint_high))
        assert np.any(t == (idx.joint_high if sign > 0 else idx.joint_low))


def test_joint_targets_default_scale(locomotion_env):
    env = locomotion_env
    idx = env.index
    home = idx.home_qpos[idx.qpos_joints]
    np.testing.assert_allclose(np.asarray(env.joint_targets(jnp.zeros(12))), home)
    for sign in (-1.0, 1.0):
        t = np.asarray(env.joint_targets(jnp.full(12, 5.0 * sign)))
        np.testing.assert_allclose(t, home + sign * 0.5, rtol=1e-6)  # locomotion's reach
        assert np.all(t >= idx.joint_low) and np.all(t <= idx.joint_high)


def test_control_is_the_filtered_joint_targets(locomotion_env):
    """`control`, what a step sends the motors: at rest on the home targets a zero action
    holds them, and a full action moves ctrl in one step only the filter's first
    coefficient of the way to its joint targets (a 5 Hz low-pass at 100 Hz: ~2 %)."""
    env = locomotion_env
    b, a = butterworth2(env.config.filter_cutoff_hz, FS)
    home = env.index.home_qpos[env.index.qpos_joints]
    rest = filter_rest_state(b, a, jnp.asarray(home, jnp.float32))
    _, ctrl = env.control(rest, jnp.zeros(12))
    np.testing.assert_allclose(np.asarray(ctrl), home, atol=1e-6)
    target = np.asarray(env.joint_targets(jnp.ones(12)))
    _, ctrl = env.control(rest, jnp.ones(12))
    share = (np.asarray(ctrl) - home) / (target - home)
    np.testing.assert_allclose(share, b[0], rtol=1e-3)
    assert 0.01 < b[0] < 0.05


def test_action_scale_is_the_tasks_unless_the_config_sets_it():
    backflip = get_task("backflip")
    assert backflip.action_scale == 0.8 and get_task("barrel_roll").action_scale == 0.5
    assert get_task("wall_backflip").action_scale == get_task("double_jump").action_scale == 0.8
    assert Env(backflip).action_scale == 0.8
    env = Env(backflip, EnvConfig(action_scale=0.3))
    idx = env.index
    home = idx.home_qpos[idx.qpos_joints]
    t = np.asarray(env.joint_targets(jnp.full(12, 0.5)))
    np.testing.assert_allclose(t, np.clip(home + 0.15, idx.joint_low, idx.joint_high), rtol=1e-6)


def test_a_run_config_writes_in_the_tasks_action_scale():
    from mjx_skills.config import PRESETS, override, with_task_defaults

    config = with_task_defaults(override(PRESETS["tiny"], task="backflip"))
    assert config.env.action_scale == 0.8  # config.json keeps it if the task's default moves
    chosen = override(PRESETS["tiny"], task="backflip", **{"env.action_scale": 0.3})
    assert with_task_defaults(chosen).env.action_scale == 0.3


def test_a_run_config_writes_in_the_tasks_noise_cap_unless_the_run_sets_one():
    """The running jump caps its noise at 0.3 from mu 0.12; a run's own cap, or a start
    given alone (which validation then refuses), is left as the run said."""
    from mjx_skills.config import PRESETS, override, with_task_defaults

    def cap(**fields):
        ppo = with_task_defaults(override(PRESETS["tiny"], **fields)).ppo
        return ppo.max_action_std, ppo.max_action_std_from_mu

    assert cap(task="running_jump") == (0.3, 0.12)
    assert cap(task="locomotion") == (None, 0.0)
    assert cap(task="running_jump", **{"ppo.max_action_std": 100.0}) == (100.0, 0.0)
    assert cap(task="running_jump", **{"ppo.max_action_std_from_mu": 0.5}) == (None, 0.5)


def test_a_run_config_writes_in_the_tasks_curriculum_metric_unless_the_run_names_one():
    """The running jump's rule judges the success rate against 0.85, the others' the
    return; a threshold given alone is in the task's metric's units. A run that names the
    return gets the task's R_bar for it (5.5): runs saved before the running jump judged
    success name the return and resume on it, never on the success rate against 5.5."""
    from mjx_skills.config import PRESETS, override, with_task_defaults
    from mjx_skills.fork import forked_config

    def judging(**fields):
        config = with_task_defaults(override(PRESETS["tiny"], **fields))
        config.validate()
        return config.curriculum_metric, config.curriculum_threshold, config.curriculum_r_bar()

    assert judging(task="running_jump") == ("success", 0.85, 0.85)
    assert judging(task="backflip") == ("return", 4.5, 4.5)
    assert judging(task="running_jump", curriculum_threshold=0.9) == ("success", 0.9, 0.9)
    # as runs were saved before: the return named, no threshold (the task's R_bar)
    assert judging(task="running_jump", curriculum_metric="return") == ("return", None, 5.5)
    assert judging(task="backflip", curriculum_metric="return") == ("return", None, 4.5)
    with pytest.raises(ValueError, match="needs a curriculum threshold"):
        judging(task="running_jump", curriculum_metric="cleared")
    with pytest.raises(ValueError, match=r"success rate must be in \[0, 1\), got 5.5"):
        judging(task="running_jump", curriculum_threshold=5.5)
    # a fork onto another metric drops the source's threshold, which judged the old one
    gated = with_task_defaults(override(PRESETS["tiny"], task="running_jump"))
    paper = forked_config(gated, {}, {}, curriculum_metric="return")
    assert (paper.curriculum_metric, paper.curriculum_r_bar()) == ("return", 5.5)
    with pytest.raises(ValueError, match="needs a curriculum threshold"):
        forked_config(gated, {}, {}, curriculum_metric="cleared").validate()


# --- divergence, time-out, mu bookkeeping -------------------------------------------------


@pytest.mark.parametrize("bad", [np.nan, 1e6])
def test_diverged_env_is_reset(env_step, reset_state, bad):
    s = reset_state.replace(
        physics=reset_state.physics.replace(qvel=reset_state.physics.qvel.at[0].set(bad))
    )
    s2, out = env_step(s, zero_action(), mus(0.7))
    diverged = np.asarray(out.diverged)
    np.testing.assert_array_equal(diverged, [True, False, False])
    assert bool(out.done[0]) and bool(out.truncated[0]) and not bool(out.terminated[0])
    assert float(out.reward[0]) == 0.0
    assert not bool(out.success[0])
    assert np.isfinite(np.asarray(out.reward)).all()
    assert np.isfinite(np.asarray(out.episode_return)).all()
    # A fresh episode, at the current mu.
    assert int(s2.steps[0]) == 0
    assert np.isfinite(np.asarray(s2.obs[0])).all()
    assert np.isfinite(np.asarray(s2.physics.qpos[0])).all()
    assert np.isfinite(np.asarray(s2.physics.qvel[0])).all()
    assert float(s2.mu[0]) == np.float32(0.7)
    assert float(s2.episode_return[0]) == 0.0
    # The others are untouched by it.
    assert not np.asarray(out.done[1:]).any()
    np.testing.assert_array_equal(np.asarray(s2.steps[1:]), [1, 1])
    np.testing.assert_array_equal(np.asarray(s2.mu[1:]), np.full(2, 0.3, np.float32))
    assert np.isfinite(np.asarray(s2.obs)).all()


def test_diverged_env_logs_zero_terms(env_step, reset_state):
    # A finite state whose physics blows up in this step (a joint far out of range).
    s = reset_state.replace(
        physics=reset_state.physics.replace(qpos=reset_state.physics.qpos.at[0, 7].set(1e30))
    )
    s2, out = env_step(s, zero_action(), mus(0.3))
    assert bool(out.diverged[0]) and float(out.reward[0]) == 0.0
    for k, v in out.terms.items():
        assert float(v[0]) == 0.0, k


def test_time_out_auto_resets(locomotion_env, env_step, reset_state):
    T = locomotion_env.task.episode_length
    s = reset_state.replace(steps=reset_state.steps.at[1].set(T - 1))
    s2, out = env_step(s, zero_action(), mus(0.3))
    np.testing.assert_array_equal(np.asarray(out.done), [False, True, False])
    np.testing.assert_array_equal(np.asarray(out.truncated), [False, True, False])
    assert not np.asarray(out.terminated).any() and not np.asarray(out.diverged).any()
    assert int(out.episode_length[1]) == T
    np.testing.assert_array_equal(np.asarray(s2.steps), [1, 0, 1])
    assert float(s2.episode_return[1]) == 0.0
    assert not np.asarray(s2.last_action[1]).any()
    assert int(s2.memory.steps[1]) == 0 and float(s2.memory.error_sum[1]) == 0.0
    np.testing.assert_array_equal(np.asarray(s2.memory.steps), [1, 0, 1])
    # The episode return reported is the one that just ended, reward of this step included.
    assert float(out.episode_return[1]) == pytest.approx(float(out.reward[1]))


def test_episode_reports_its_mu(locomotion_env, env_step, reset_state):
    T = locomotion_env.task.episode_length
    s = reset_state.replace(steps=reset_state.steps.at[2].set(T - 1))
    s2, out = env_step(s, zero_action(), mus(0.7))
    np.testing.assert_array_equal(np.asarray(out.episode_mu), np.full(N, 0.3, np.float32))
    np.testing.assert_array_equal(np.asarray(s2.mu), np.array([0.3, 0.3, 0.7], np.float32))
    # The new episode's command is the target speed at mu 0.7; the others keep mu 0.3's.
    sl = slices(locomotion_env.layout)["command"]
    np.testing.assert_allclose(np.asarray(s2.obs[:, sl]).ravel(), [1.1, 1.1, 1.9], rtol=1e-6)


def test_config_validation():
    for bad in (
        dict(substeps=0),
        dict(filter_cutoff_hz=8.0),
        dict(filter_cutoff_hz=0.0),
        dict(obs="pixels"),
        dict(action_scale=0.0),
        dict(action_scale=3.5),
        dict(impl="cuda"),
    ):
        with pytest.raises(ValueError):
            dataclasses.replace(EnvConfig(), **bad).validate()
    EnvConfig().validate()


# --- frames ------------------------------------------------------------------------------


def test_gravity_identity_quaternion():
    g = rotate_inverse(jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.array([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(np.asarray(g), [0.0, 0.0, -1.0])


def test_gravity_pitched_90_degrees():
    # +90 deg about y: the nose (trunk x) points down, so gravity reads along +x.
    q = jnp.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0], jnp.float32)
    g = rotate_inverse(q, jnp.array([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(np.asarray(g), [1.0, 0.0, 0.0], atol=1e-6)


def test_gravity_rolled_90_degrees():
    # +90 deg about x: the trunk's y axis points up, so gravity reads along -y.
    q = jnp.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0], jnp.float32)
    g = rotate_inverse(q, jnp.array([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(np.asarray(g), [0.0, -1.0, 0.0], atol=1e-6)


def test_rotate_and_rotate_inverse_match_mujoco_and_undo_each_other():
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        qinv, to_world, to_body = np.zeros(4), np.zeros(3), np.zeros(3)
        mujoco.mju_negQuat(qinv, q)
        mujoco.mju_rotVecQuat(to_body, v, qinv)
        mujoco.mju_rotVecQuat(to_world, v, q)
        qj, vj = jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32)
        np.testing.assert_allclose(np.asarray(rotate_inverse(qj, vj)), to_body, atol=1e-5)
        np.testing.assert_allclose(np.asarray(rotate(qj, vj)), to_world, atol=1e-5)
        np.testing.assert_allclose(np.asarray(rotate(qj, rotate_inverse(qj, vj))), v, atol=1e-5)


def test_robot_state_frames(locomotion_env):
    idx = locomotion_env.index
    qpos = np.array(idx.home_qpos)
    qpos[3:7] = [2 * np.cos(np.pi / 4), 0.0, 0.0, 2 * np.sin(np.pi / 4)]  # yaw 90, unnormalised
    qvel = np.zeros(18, np.float32)
    qvel[0:3] = [1.0, 0.0, 0.0]  # world-frame linear velocity
    qvel[3:6] = [0.1, 0.2, 0.3]
    r = robot_state(idx, jnp.asarray(qpos), jnp.asarray(qvel), jnp.zeros(12))
    np.testing.assert_allclose(np.linalg.norm(np.asarray(r.trunk_quat)), 1.0, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(r.trunk_lin_vel), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(r.trunk_lin_vel_local), [0.0, -1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(r.trunk_ang_vel), [0.1, 0.2, 0.3])
    np.testing.assert_allclose(np.asarray(r.gravity), [0.0, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(r.joint_pos), qpos[idx.qpos_joints])


def test_touching_warp_reads_each_worlds_own_pairs_from_the_shared_list():
    """A hand-built batch contact list: slots past `nacon` touch nothing, whatever they
    hold (here world 0, as warp allocates them, with negative distances); geoms in either
    order name the same pair; a pair listed twice reads the same."""
    pairs = np.array([[1, 2], [3, 4], [2, 1]])  # the third is the first, reversed
    geom = [[2, 1], [3, 4], [3, 4], [5, 6], [1, 2], [1, 2], [3, 4]]
    dist = [-0.01, -0.02, 0.01, -0.03, -0.01, -0.01, -0.05]
    world = [2, 0, 1, 1, 1, 0, 0]  # the last two slots are past nacon
    contacts = types.SimpleNamespace(
        contact__geom=jnp.array(geom),
        contact__dist=jnp.array(dist),
        contact__worldid=jnp.array(world),
        nacon=jnp.array([5]),
    )
    data = types.SimpleNamespace(_impl=contacts)
    flags = jax.vmap(lambda _: touching_warp(data, pairs, 3), axis_name=ENV_AXIS)(jnp.arange(3))
    expected = [[False, True, False], [True, False, True], [True, False, True]]
    np.testing.assert_array_equal(flags, expected)


# --- the default MJX implementation ---------------------------------------------------


@pytest.fixture
def on_cuda(monkeypatch):
    """This process as if on one CUDA GPU with MuJoCo Warp installed; yields a setter for
    the device's platform version (e.g. ROCm's)."""
    from mjx_skills import env as env_module

    device = types.SimpleNamespace(
        platform="gpu", client=types.SimpleNamespace(platform_version="cuda 12080")
    )
    monkeypatch.setattr(env_module, "warp_installed", lambda: True)
    monkeypatch.setattr(env_module.jax, "devices", lambda: [device])
    yield lambda version: setattr(device.client, "platform_version", version)


def test_default_impl_is_jax_on_the_cpu():
    from mjx_skills.env import WARP_FROM_ENVS, default_impl

    assert default_impl(WARP_FROM_ENVS) == "jax"  # this machine: the CPU, warp or not


def test_default_impl_is_warp_on_one_cuda_gpu_at_measured_sizes(on_cuda):
    from mjx_skills.env import WARP_FROM_ENVS, default_impl

    assert default_impl(WARP_FROM_ENVS) == "warp"
    assert default_impl(32768) == "warp"
    assert default_impl(WARP_FROM_ENVS - 1) == "jax"  # smaller batches: unmeasured
    assert default_impl(WARP_FROM_ENVS, num_devices=2) == "jax"
    on_cuda("rocm 6.1")
    assert default_impl(WARP_FROM_ENVS) == "jax"


def test_default_impl_needs_mujoco_warp(on_cuda, monkeypatch):
    from mjx_skills import env as env_module

    monkeypatch.setattr(env_module, "warp_installed", lambda: False)
    assert env_module.default_impl(32768) == "jax"


def test_a_new_run_takes_the_default_impl_unless_it_names_one(on_cuda):
    from mjx_skills.config import PRESETS
    from mjx_skills.stages import load_recipe, starting_config

    gpu, cpu = PRESETS["gpu"], PRESETS["cpu"]
    assert starting_config(gpu, "backflip", None, {}, {}).env.impl == "warp"
    assert starting_config(gpu, "backflip", None, {}, {}, num_devices=2).env.impl == "jax"
    assert starting_config(cpu, "backflip", None, {}, {}).env.impl == "jax"  # 64 envs
    named = starting_config(gpu, "backflip", None, {}, {"env.impl": "jax"})
    assert named.env.impl == "jax"
    recipe = load_recipe("running_jump")
    assert starting_config(gpu, "running_jump", recipe, {}, {}).env.impl == "warp"
