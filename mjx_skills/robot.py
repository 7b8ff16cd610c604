"""The robot: its spec (every robot-specific name and number) and the state tasks read.

Bring your own quadruped by writing another `RobotSpec`: the env resolves every index
from the names here when it is built, so nothing else in the code knows the Go1.

Two kinds of root: a free joint (the 3-D robot), or three planar joints (slide x, slide
z, hinge about y: the 2-D robot of the double jump). A spec may also mirror the left legs
onto the right ones: the policy then commands (and observes) the right legs only.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

FRONT_LEGS = ("FR", "FL")
HIND_LEGS = ("RR", "RL")
LEGS = FRONT_LEGS + HIND_LEGS
JOINTS_PER_LEG = ("abduction", "hip", "knee")


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """Names that tie the env to one robot model."""

    root_joints: tuple[str, ...] = ("root",)  # one free joint, or planar (x, z, pitch)
    trunk_body: str = "trunk"
    trunk_geom: str = "trunk"
    # the trunk collision box's half sizes (m), as in assets/go1_body.xml (a test checks):
    # pure functions of the state (clearance, "past the obstacle") need them without a model
    trunk_half_sizes: tuple[float, float, float] = (0.125, 0.04, 0.057)
    # how far the hips sit ahead of (front) and behind (hind) the trunk's centre (m), as in
    # assets/go1_body.xml (a test checks): where the legs hang from, for the same reason
    hip_offset_x: float = 0.1881
    joints: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEGS for j in JOINTS_PER_LEG)
    feet: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)
    calves: tuple[str, ...] = tuple(f"{leg}_calf" for leg in LEGS)
    home_key: str = "home"
    mirror_left: bool = False  # left legs copy the right ones (abduction sign flipped)

    @property
    def collision_geoms(self) -> tuple[str, ...]:
        """Trunk, feet, calves: what scenes pair with their obstacles, in this order."""
        return (self.trunk_geom, *self.feet, *self.calves)

    def pairs_with(self, scene_geom: str) -> tuple[str, ...]:
        """The scene's pair names for `scene_geom` against each collision geom, named
        `<robot geom>_<scene geom>` as the scenes in assets/ name them."""
        return tuple(f"{g}_{scene_geom}" for g in self.collision_geoms)


GO1 = RobotSpec()
GO1_PLANAR = RobotSpec(root_joints=("root_x", "root_z", "root_pitch"), mirror_left=True)
PLANAR_AXES = ((1, 0, 0), (0, 0, 1), (0, 1, 0))  # slide x, slide z, hinge about y


def mirror_matrix(joints: tuple[str, ...]) -> np.ndarray:
    """[12, 6]: joint offsets from the right legs' commands; a left leg takes its right
    twin's, with the abduction negated (mirrored in the sagittal plane)."""
    right = [j for j in joints if j[1] == "R"]  # FR_*, RR_*
    m = np.zeros((len(joints), len(right)), np.float32)
    for row, name in enumerate(joints):
        twin = name[0] + "R" + name[2:]
        m[row, right.index(twin)] = -1.0 if name[1] == "L" and "abduction" in name else 1.0
    return m


@dataclasses.dataclass(frozen=True)
class RobotIndex:
    """Addresses resolved from a `RobotSpec` on one compiled model (numpy, static)."""

    qpos_joints: np.ndarray  # [12] qpos addresses of the actuated joints
    qvel_joints: np.ndarray  # [12] qvel addresses
    home_qpos: np.ndarray  # [nq]
    home_ctrl: np.ndarray  # [nu] joint targets of the home pose
    joint_low: np.ndarray  # [12] joint range
    joint_high: np.ndarray
    torque_limit: np.ndarray  # [12] actuator force limits
    planar: bool  # three planar root joints instead of a free joint
    command: np.ndarray  # [12, n_action]: joint-target offsets from an action
    commanded: np.ndarray  # [n_action] which of the 12 joints the policy commands
    trunk_body: int
    trunk_geom: int
    feet: np.ndarray  # foot geom ids

    @classmethod
    def resolve(cls, model: mujoco.MjModel, spec: RobotSpec = GO1) -> RobotIndex:
        def jid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if i < 0:
                raise ValueError(f"model has no joint named {name!r}")
            return i

        roots = [jid(n) for n in spec.root_joints]
        planar = len(roots) == 3
        if len(roots) == 1:
            if model.jnt_type[roots[0]] != mujoco.mjtJoint.mjJNT_FREE or roots[0] != 0:
                raise ValueError(f"{spec.root_joints[0]!r} must be the first joint, a free one")
        else:
            kinds = [
                mujoco.mjtJoint.mjJNT_SLIDE,
                mujoco.mjtJoint.mjJNT_SLIDE,
                mujoco.mjtJoint.mjJNT_HINGE,
            ]
            ok = len(roots) == 3 and roots == [0, 1, 2]
            ok = ok and all(model.jnt_type[j] == k for j, k in zip(roots, kinds, strict=True))
            ok = ok and np.allclose(model.jnt_axis[roots], PLANAR_AXES)
            if not ok:
                raise ValueError(
                    "planar root joints must be the first three: slide x, slide z, hinge y"
                )
        joints = [jid(n) for n in spec.joints]
        acts = [model.actuator(n).trnid[0] for n in spec.joints]
        if acts != joints:
            raise ValueError(
                "actuators must be named like the joints they drive, in the same order"
            )
        key = model.keyframe(spec.home_key)
        command = mirror_matrix(spec.joints) if spec.mirror_left else np.eye(len(joints))
        geom = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        return cls(
            qpos_joints=model.jnt_qposadr[joints].astype(np.int32),
            qvel_joints=model.jnt_dofadr[joints].astype(np.int32),
            home_qpos=np.array(key.qpos, np.float32),
            home_ctrl=np.array(key.ctrl, np.float32),
            joint_low=model.jnt_range[joints, 0].astype(np.float32),
            joint_high=model.jnt_range[joints, 1].astype(np.float32),
            torque_limit=model.actuator_forcerange[:, 1].astype(np.float32),
            planar=planar,
            command=command.astype(np.float32),
            commanded=np.argmax(command, axis=0).astype(np.int32),  # each column's own joint
            trunk_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.trunk_body),
            trunk_geom=geom(spec.trunk_geom),
            feet=np.array([geom(n) for n in spec.feet], np.int32),
        )


@struct.dataclass
class RobotState:
    """What a task sees of the robot after a control step (one env; batch axes in front).

    Derived from qpos/qvel alone (plus the actuator forces of the last substep), so it can
    be built at reset without a forward pass.
    """

    trunk_pos: jax.Array  # [3] world
    trunk_quat: jax.Array  # [4] world, wxyz
    trunk_lin_vel: jax.Array  # [3] world frame
    trunk_lin_vel_local: jax.Array  # [3] trunk frame
    trunk_ang_vel: jax.Array  # [3] trunk frame (roll, pitch, yaw rates)
    gravity: jax.Array  # [3] unit gravity direction in the trunk frame (what an IMU reads)
    joint_pos: jax.Array  # [12]
    joint_vel: jax.Array  # [12]
    joint_torque: jax.Array  # [12]
    # [len(task.contact_pairs)]: 1.0 where that contact pair touched in the control step
    contacts: jax.Array = struct.field(default_factory=lambda: jnp.zeros((0,)))


def rotate(quat: jax.Array, v: jax.Array) -> jax.Array:
    """Express trunk-frame vector `v` in the world frame, by unit quaternion `quat` (wxyz)."""
    w, u = quat[0], quat[1:]
    # R v = v + 2w (u x v) + 2 u x (u x v)
    t = jnp.cross(u, v)
    return v + 2.0 * w * t + 2.0 * jnp.cross(u, t)


def rotate_inverse(quat: jax.Array, v: jax.Array) -> jax.Array:
    """Express world vector `v` in the frame of unit quaternion `quat` (wxyz)."""
    w, u = quat[0], quat[1:]
    # R^T v = v - 2w (u x v) + 2 u x (u x v)
    t = jnp.cross(u, v)
    return v - 2.0 * w * t + 2.0 * jnp.cross(u, t)


def robot_state(
    index: RobotIndex,
    qpos: jax.Array,
    qvel: jax.Array,
    torque: jax.Array,
    contacts: jax.Array | None = None,
) -> RobotState:
    """Build the task-facing robot state of one env from its generalised coordinates.

    A planar robot's state is the 3-D one with y, roll and yaw at zero, so tasks need not
    know which robot they drive."""
    if index.planar:
        zero, pitch = jnp.zeros(()), qpos[2]
        trunk_pos = jnp.stack([qpos[0], zero, qpos[1]])
        quat = jnp.stack([jnp.cos(pitch / 2), zero, jnp.sin(pitch / 2), zero])
        lin_vel = jnp.stack([qvel[0], zero, qvel[1]])
        ang_vel = jnp.stack([zero, qvel[2], zero])  # about y: world and trunk frame agree
    else:
        trunk_pos = qpos[0:3]
        quat = qpos[3:7] / jnp.linalg.norm(qpos[3:7])
        lin_vel = qvel[0:3]  # a free joint's linear velocity is in the world frame...
        ang_vel = qvel[3:6]  # ...and its angular velocity in the body frame.
    return RobotState(
        trunk_pos=trunk_pos,
        trunk_quat=quat,
        trunk_lin_vel=lin_vel,
        trunk_lin_vel_local=rotate_inverse(quat, lin_vel),
        trunk_ang_vel=ang_vel,
        gravity=rotate_inverse(quat, jnp.array([0.0, 0.0, -1.0])),
        joint_pos=qpos[index.qpos_joints],
        joint_vel=qvel[index.qvel_joints],
        joint_torque=torque,
        contacts=jnp.zeros((0,)) if contacts is None else contacts,
    )
