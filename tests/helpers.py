"""Shared test helpers: hand-built robot states for the task tests (no physics: each field
set directly), contact checks against MuJoCo C, and a silent progress printer."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from mjx_skills.robot import RobotState, rotate_inverse


def hand_robot(
    x=0.0, y=0.0, z=0.28, vx=0.0, pitch=0.0, pitch_rate=0.0, contacts=(), n_contacts=0
) -> RobotState:
    """A robot at (x, y, z), pitched by `pitch` (rad, about y), moving forward at `vx`,
    turning at `pitch_rate`, with the task's contact pairs `contacts` (indices) touching."""
    q = jnp.asarray([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0], jnp.float32)
    c = np.zeros(n_contacts, np.float32)
    c[list(contacts)] = 1.0
    return RobotState(
        trunk_pos=jnp.asarray([x, y, z], jnp.float32),
        trunk_quat=q,
        trunk_lin_vel=jnp.asarray([vx, 0.0, 0.0], jnp.float32),
        trunk_lin_vel_local=jnp.asarray([vx, 0.0, 0.0], jnp.float32),
        trunk_ang_vel=jnp.asarray([0.0, pitch_rate, 0.0], jnp.float32),
        gravity=rotate_inverse(q, jnp.asarray([0.0, 0.0, -1.0])),
        joint_pos=jnp.zeros(12),
        joint_vel=jnp.zeros(12),
        joint_torque=jnp.zeros(12),
        contacts=jnp.asarray(c),
    )


def c_touching_pairs(env, qpos, ctrl, mocap_pos, mocap_quat) -> set[str]:
    """Names of the env task's contact pairs that MuJoCo C finds touching during one
    control step's substeps from this pose at rest (what the env ORs over its substeps)."""
    import mujoco

    m = env.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = np.asarray(qpos), np.asarray(ctrl)
    d.mocap_pos[:], d.mocap_quat[:] = np.asarray(mocap_pos), np.asarray(mocap_quat)
    found = set()
    for _ in range(env.config.substeps):
        mujoco.mj_step(m, d)  # d.contact: the collision at the start of this step
        found |= {
            frozenset((int(c.geom1), int(c.geom2))) for c in d.contact[: d.ncon] if c.dist < 0
        }

    def pair(name: str) -> frozenset:
        return frozenset((int(m.pair(name).geom1[0]), int(m.pair(name).geom2[0])))

    return {name for name in env.task.contact_pairs if pair(name) in found}


def env_touching_pairs(env, physics, ctrl) -> set[str]:
    """Names of the contact pairs the env reports touching in one physics step."""
    import jax

    _, _, contacts = jax.jit(env.physics_step)(physics, ctrl)
    return {n for n, c in zip(env.task.contact_pairs, np.asarray(contacts), strict=True) if c}


def quiet(_line: str) -> None:
    """A `say` for training calls whose progress lines the test does not read."""
