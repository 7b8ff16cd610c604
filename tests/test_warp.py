"""MJX's Warp implementation (impl="warp"), on warp's CPU device: the same physics and the
same per-world contact flags as impl="jax", and a whole training iteration through it.

Warp's contacts are one list for the whole batch, so the tests put the worlds of one
batch in different poses (some with their front feet in the wall's ramp, some clear of
it): a world must see its own contacts and none of its neighbours'.
Skipped where MuJoCo Warp is not installed (`pip install -e ".[dev]"` installs it).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import c_touching_pairs

from mjx_skills.config import PRESETS, override
from mjx_skills.env import ENV_AXIS, Env, EnvConfig, warp_installed
from mjx_skills.tasks import double_jump, wall_backflip
from mjx_skills.train import train

pytestmark = pytest.mark.skipif(not warp_installed(), reason="MuJoCo Warp is not installed")

N = 4
STEPS = 6
RAMP_X = np.array([1.35, 0.0, 1.35, 0.3])  # trunk x per world: worlds 0 and 2 on the ramp


def make_env(impl: str) -> Env:
    return Env(wall_backflip.TASK, EnvConfig(impl=impl, init_joint_noise=0.0, init_vel_noise=0.0))


def start_on_ramp(env: Env):
    """The batch's start: every world at rest, its trunk at its `RAMP_X`."""
    state = jax.jit(env.reset_batch)(jax.random.split(jax.random.key(0), N), jnp.zeros(N))
    qpos = state.physics.qpos.at[:, 0].set(RAMP_X)
    return state.replace(physics=state.physics.replace(qpos=qpos))


@pytest.fixture(scope="module")
def rollouts():
    """qpos [STEPS, N, nq] and contact flags [STEPS, N, pairs] of both impls from the same
    start (per-world trunk x) under the same random actions; and that start."""
    out = {}
    for impl in ("jax", "warp"):
        env = make_env(impl)
        state = start_on_ramp(env)
        step = jax.jit(env.step_batch)
        actions = jax.random.uniform(jax.random.key(1), (STEPS, N, env.action_size), minval=-1)
        qpos, contacts = [], []
        for a in actions:
            state, _ = step(state, a, jnp.zeros(N))
            qpos.append(np.asarray(state.physics.qpos))
            contacts.append(np.asarray(state.contacts))
        out[impl] = np.stack(qpos), np.stack(contacts)
    return out


def test_warp_steps_the_same_physics_as_jax(rollouts):
    (q_jax, _), (q_warp, _) = rollouts["jax"], rollouts["warp"]
    assert np.all(np.isfinite(q_warp))
    np.testing.assert_allclose(q_warp[0], q_jax[0], atol=1e-4)  # one control step
    np.testing.assert_allclose(q_warp, q_jax, atol=5e-3)  # a few: float order drifts apart


def test_each_world_sees_its_own_contacts(rollouts):
    (_, c_jax), (_, c_warp) = rollouts["jax"], rollouts["warp"]
    first_jax, first_warp = c_jax[0], c_warp[0]
    np.testing.assert_array_equal(first_warp, first_jax)
    names = wall_backflip.TASK.contact_pairs
    wall = [i for i, n in enumerate(names) if n.endswith("_wall")]
    on_ramp = first_warp[:, wall].any(axis=1)
    np.testing.assert_array_equal(on_ramp, [True, False, True, False])


def test_warp_contacts_match_mujoco_c():
    env = make_env("warp")
    physics = start_on_ramp(env).physics
    ctrl = jnp.broadcast_to(jnp.asarray(env.index.home_ctrl), (N, env.action_size))

    def batch_step(p, c):
        return jax.vmap(lambda p, c: env.physics_step(p, c, nworld=N), axis_name=ENV_AXIS)(p, c)

    _, _, contacts = jax.jit(batch_step)(physics, ctrl)
    names = env.task.contact_pairs
    for w in range(N):
        got = {n for n, c in zip(names, np.asarray(contacts[w]), strict=True) if c}
        p = jax.tree.map(lambda x, w=w: x[w], physics)
        assert got == c_touching_pairs(env, p.qpos, ctrl[w], p.mocap_pos, p.mocap_quat), w


# The planar robot fallen against the platform's front face at mu = 1, trunk, calves and
# feet in contact: MuJoCo C makes 21 contacts of this pose, 100 constraint rows, past the 64
# rows per world that warp allocates by default (which dropped contacts on landing).
PILED_QPOS = [1.98, 0.29, -0.16, 0.86, -0.08, -0.39, -0.38, 0.78, -0.11, 1.08, -0.45, 0.62]
PILED_QPOS += [-0.51, 0.64, -1.16]


def c_constraint_rows(env, qpos, mocap_pos, mocap_quat) -> int:
    import mujoco

    d = mujoco.MjData(env.mj_model)
    d.qpos[:], d.mocap_pos[:], d.mocap_quat[:] = qpos, mocap_pos, mocap_quat
    mujoco.mj_forward(env.mj_model, d)
    return d.nefc


def test_warp_has_a_row_for_every_constraint_of_a_pile_up():
    """Each world's constraint rows (warp's njmax) hold all that a pile-up of contacts on
    the platforms makes: warp counts them past its arrays' end and drops the rest."""
    from mujoco import mjx

    env = Env(double_jump.TASK, EnvConfig(impl="warp"))
    boxes = jax.jit(env.reset_batch)(jax.random.split(jax.random.key(0), 2), jnp.ones(2)).physics
    template = env.data_template(2)

    def rows_used(mocap_pos, mocap_quat):
        data = template.replace(qpos=jnp.asarray(PILED_QPOS), mocap_pos=mocap_pos)
        return mjx.forward(env.model, data.replace(mocap_quat=mocap_quat))._impl.nefc

    used = jax.jit(jax.vmap(rows_used))(boxes.mocap_pos, boxes.mocap_quat)
    c_rows = c_constraint_rows(env, PILED_QPOS, boxes.mocap_pos[0], boxes.mocap_quat[0])
    assert c_rows > 64  # the pose asks for more than warp's default
    assert np.all(used > 64) and np.all(used <= template._impl.efc__J.shape[0]), used


def test_warp_asks_for_the_batch_api():
    env = make_env("warp")
    state = jax.jit(env.reset)(jax.random.key(0), jnp.float32(0.0))
    with pytest.raises(ValueError, match="reset_batch/step_batch"):
        env.step(state, jnp.zeros(env.action_size), jnp.float32(0.0))


def test_a_training_run_on_warp(tmp_path):
    config = override(PRESETS["tiny"], task="wall_backflip", **{"env.impl": "warp"})
    steps = 2 * config.ppo.env_steps_per_iteration
    row = train(override(config, total_steps=steps), tmp_path / "run")
    assert row["env_steps"] == steps
    assert np.isfinite(row["step_reward"]) and np.isfinite(row["loss/total_loss"])
    assert (tmp_path / "run" / "checkpoints").is_dir()
