"""The physics env: one MJX quadruped with a task plugged in, pure `reset` and `step`.

`reset` and `step` act on one env; `reset_batch` and `step_batch` are their `vmap`s, which
the trainer scans over time with the batch axis inside the scan (the layout that runs at
the physics ceiling). Physics runs at 400 Hz, the policy at 100 Hz: each control step is
`substeps` MJX steps.

An action is an offset from the home pose, scaled and clipped to the joint ranges, then
smoothed by a second-order Butterworth low-pass filter (the paper's jerk filter) whose
state lives in the env state. Episodes end on the task's termination (with its penalty),
on time-out, or when the physics diverges (NaN or runaway velocity): that env is reset
and the event counted, and its transition is marked truncated with a zero reward, so no
NaN reaches the optimizer. Finished envs are reset in place (auto-reset); an episode is
played at the mu it started with, and reports it, so the curriculum can tell which
episodes ran at the current difficulty.

What a task may add to the world: mocap bodies placed from its parameters at each reset
(obstacles, platforms, walls: per-env data, no model rebuild), the contact pairs it reads
(`RobotState.contacts`, ORed over the substeps), and an assistive wrench on the trunk
computed from the last control step's contacts (the wall backflip's help).

The env state keeps only the physics state that `mjx.step` needs (qpos, qvel, warm
start, mocap poses), not a whole `mjx.Data`: a small scan carry and a small checkpoint,
and everything else is recomputed by the next step's forward pass anyway.

Both MJX implementations run here. impl="jax" works per env under any vmap. impl="warp"
(MuJoCo Warp kernels; needs warp-lang and mujoco-warp) steps every world of a batch in one
kernel call, and its contact buffer is shared by the batch (each contact names its world),
so it runs through `reset_batch`/`step_batch` only: they know the batch size (the contact
budget scales with it) and name the vmap axis (a world finds its own contacts by index).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib.resources
import importlib.util
import io

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

# mujoco.mjx prints "Failed to import warp" to stdout when the optional `warp` extra is
# absent; that is expected on the CPU path, so keep it out of our output.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

from mjx_skills.robot import RobotIndex, RobotSpec, RobotState, robot_state
from mjx_skills.task import CONTROL_DT, Memory, Params, Task

OBS_VARIANTS = ("full", "reduced")
IMPLS = ("jax", "warp")
# rad per unit of action: 3 rad from the home pose already passes both ends of the hip and
# calf ranges and the thigh's lower end (up to 3.9 of its 4.5 rad); more mostly saturates
MAX_ACTION_SCALE = 3.0
ENV_AXIS = "envs"  # the vmap axis of `reset_batch`/`step_batch`: a world's index in its batch


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    substeps: int = 4  # physics steps per control step: 400 Hz / 100 Hz
    action_scale: float | None = None  # rad of joint-target offset per unit; None: the task's
    filter_cutoff_hz: float = 5.0  # low-pass on joint targets; the paper keeps it < 7.5 Hz
    obs: str = "full"  # "full" or "reduced" (no global trunk position)
    init_joint_noise: float = 0.05  # rad, uniform, on the home pose at reset
    init_vel_noise: float = 0.05  # m/s and rad/s, uniform, at reset
    max_speed: float = 100.0  # |qvel| beyond this counts as diverged physics
    impl: str = "jax"  # MJX implementation

    def validate(self) -> None:
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps}")
        if not 0.0 < self.filter_cutoff_hz < 7.5:
            raise ValueError(f"filter cutoff must be in (0, 7.5) Hz, got {self.filter_cutoff_hz}")
        if self.obs not in OBS_VARIANTS:
            raise ValueError(f"obs must be one of {OBS_VARIANTS}, got {self.obs!r}")
        if self.action_scale is not None and not 0.0 < self.action_scale <= MAX_ACTION_SCALE:
            raise ValueError(
                f"action scale must be in (0, {MAX_ACTION_SCALE:g}] rad, got {self.action_scale}"
            )
        if self.impl not in IMPLS:
            raise ValueError(f"impl must be one of {IMPLS}, got {self.impl!r}")

    def for_task(self, task: Task) -> EnvConfig:
        """This config with the task's own defaults written in where it leaves them to the
        task (the action scale): the one place that rule lives."""
        if self.action_scale is not None:
            return self
        return dataclasses.replace(self, action_scale=task.action_scale)


# --- low-pass filter -------------------------------------------------------------------


def butterworth2(cutoff_hz: float, sample_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Second-order Butterworth low-pass (bilinear transform): b[3], a[3] with a[0] = 1."""
    k = np.tan(np.pi * cutoff_hz / sample_hz)
    norm = 1.0 + np.sqrt(2.0) * k + k * k
    b = np.array([k * k, 2 * k * k, k * k]) / norm
    a = np.array([1.0, 2 * (k * k - 1.0), 1.0 - np.sqrt(2.0) * k + k * k]) / np.array(
        [1.0, norm, norm]
    )
    return b.astype(np.float32), a.astype(np.float32)


def filter_rest_state(b: np.ndarray, a: np.ndarray, x: jax.Array) -> jax.Array:
    """Filter state [2, n] (direct form II transposed) at rest with constant input `x`."""
    return jnp.stack([(1.0 - b[0]) * x, (b[2] - a[2]) * x])


def filter_step(
    b: np.ndarray, a: np.ndarray, z: jax.Array, x: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """One sample through the filter: returns (new state, output)."""
    y = b[0] * x + z[0]
    z0 = b[1] * x - a[1] * y + z[1]
    z1 = b[2] * x - a[2] * y
    return jnp.stack([z0, z1]), y


# --- observation -----------------------------------------------------------------------


PLANE = np.array([0, 2])  # the x and z components: what a planar robot observes of a vector


def observation_layout(
    variant: str, command_size: int, planar: bool = False, joints: int = 12
) -> list[tuple[str, int]]:
    """Named slices of the observation vector, in order. A planar robot observes vectors
    in its plane (x, z), its pitch rate, and the joints it commands."""
    v, w = (2, 1) if planar else (3, 3)
    parts = [("gravity", v), ("joint_pos", joints), ("joint_vel", joints)]
    if variant == "full":
        parts.append(("trunk_pos", v))
    parts += [("trunk_lin_vel", v), ("trunk_ang_vel", w), ("last_action", joints)]
    if command_size:
        parts.append(("command", command_size))
    return parts


def observe(
    robot: RobotState,
    home_joints: jax.Array,
    last_action: jax.Array,
    command: jax.Array,
    variant: str,
    planar: bool = False,
    commanded: np.ndarray | None = None,
) -> jax.Array:
    """The observation (see `observation_layout`); `commanded`: the joints observed."""
    vec = (lambda x: x[PLANE]) if planar else (lambda x: x)  # noqa: E731
    joints = slice(None) if commanded is None else commanded
    parts = [vec(robot.gravity), (robot.joint_pos - home_joints)[joints], robot.joint_vel[joints]]
    if variant == "full":
        parts.append(vec(robot.trunk_pos))
    ang = robot.trunk_ang_vel[1:2] if planar else robot.trunk_ang_vel
    parts += [vec(robot.trunk_lin_vel_local), ang, last_action, command]
    return jnp.concatenate(parts)


# --- state -----------------------------------------------------------------------------


@struct.dataclass
class PhysicsState:
    """The part of `mjx.Data` that carries over between steps."""

    qpos: jax.Array
    qvel: jax.Array
    qacc_warmstart: jax.Array
    mocap_pos: jax.Array | None  # None in scenes without mocap bodies
    mocap_quat: jax.Array | None


@struct.dataclass
class EnvState:
    physics: PhysicsState
    obs: jax.Array
    filter: jax.Array  # [2, 12] low-pass filter state
    last_action: jax.Array  # [action_size] (12, or 6 for a mirrored robot)
    mu: jax.Array  # the curriculum value this episode started with
    # [len(task.contact_pairs)] touched in the last control step; None if the task reads
    # none (a zero-size array cannot be checkpointed)
    contacts: jax.Array | None
    memory: Memory  # the task's per-episode memory
    steps: jax.Array  # int32 control steps into the episode
    episode_return: jax.Array
    key: jax.Array


@struct.dataclass
class StepOutput:
    """What one control step reports beside the new state (per env)."""

    reward: jax.Array
    terminated: jax.Array  # the task ended the episode (no bootstrap)
    truncated: jax.Array  # time-out or diverged physics (bootstrap masked)
    diverged: jax.Array  # the physics turned NaN / ran away; env reset
    done: jax.Array
    episode_return: jax.Array  # of the episode that ended here (valid where done)
    episode_length: jax.Array
    episode_mu: jax.Array  # the mu it was played at
    success: jax.Array  # of the episode that ended here (valid where done)
    episode_stats: dict  # the task's per-episode numbers (valid where done)
    terms: dict  # weighted reward terms


# --- env -------------------------------------------------------------------------------


def load_model(scene: str) -> mujoco.MjModel:
    """Load a scene shipped in mjx_skills/assets (or any MJCF path)."""
    path = importlib.resources.files("mjx_skills.assets") / scene
    if not path.is_file():
        path = scene
    return mujoco.MjModel.from_xml_path(str(path))


def contact_pair_geoms(model: mujoco.MjModel, names: tuple[str, ...]) -> np.ndarray:
    """[n, 2] geom ids of the named <pair>s (a task's `contact_pairs`)."""
    ids = []
    for name in names:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, name)
        if i < 0:
            raise ValueError(f"the scene has no contact pair named {name!r}")
        ids.append((model.pair_geom1[i], model.pair_geom2[i]))
    return np.array(ids, np.int32).reshape(len(names), 2)


def touching(data: mjx.Data, pair_geoms: np.ndarray) -> jax.Array:
    """[n] bool: which of the pairs (geom ids [n, 2]) are in contact (distance < 0), for
    one impl="jax" world.

    MJX keeps a fixed-size contact array per model; each slot names its two geoms (in
    either order) and is active when its distance is negative.
    """
    contact = data._impl.contact  # MJX (impl=jax) keeps the contacts in its private part
    return jnp.any(_same_pair(contact.geom, pair_geoms) & (contact.dist < 0.0)[None], axis=1)


def touching_warp(data: mjx.Data, pair_geoms: np.ndarray, nworld: int) -> jax.Array:
    """[n] bool: as `touching`, for this world of an impl="warp" batch of `nworld`.

    Warp's contacts are one list for the whole batch (its first `nacon` slots are live,
    each with its world id), unbatched even inside the vmap. So the [nworld, n] table is
    built once per batch, a scatter over the list, and each world reads its row by its
    index on the vmap axis: linear in the contacts, where matching every world against
    the whole list would be quadratic in the batch.

    The scatter writes one True per touching slot, at (its world, its pair), and drops
    every other slot (an index past the table). Writing True in any order needs no
    atomics; a max-scatter of each slot's row of flags would, and its idle slots (most of
    the list, world id 0 as allocated or a stale one) would contend for a few rows.
    """
    impl = data._impl
    pairs, which = np.unique(np.sort(pair_geoms, axis=1), axis=0, return_inverse=True)
    npair = len(pairs)
    slot = jnp.arange(impl.contact__dist.shape[0])
    live = (slot < impl.nacon[0]) & (impl.contact__dist < 0.0)
    match = _same_pair(impl.contact__geom, pairs)  # [npair, slots]; a slot is one pair
    hit = live & match.any(axis=0)
    cell = impl.contact__worldid * npair + jnp.argmax(match, axis=0)
    world_ok = (impl.contact__worldid >= 0) & (impl.contact__worldid < nworld)
    cell = jnp.where(hit & world_ok, cell, nworld * npair)
    table = jnp.zeros(nworld * npair, bool).at[cell].set(True, mode="drop")
    row = table.reshape(nworld, npair)[jax.lax.axis_index(ENV_AXIS)]
    return row[which.reshape(-1)]


def _same_pair(geom: jax.Array, pair_geoms: np.ndarray) -> jax.Array:
    """[n, ncon] bool: contact slot j (geoms [ncon, 2]) is pair i, in either order."""
    a, b = geom[:, 0], geom[:, 1]
    g1, g2 = pair_geoms[:, 0:1], pair_geoms[:, 1:2]
    return ((a == g1) & (b == g2)) | ((a == g2) & (b == g1))


def warp_installed() -> bool:
    """Whether impl="warp" can run here (MuJoCo Warp and warp-lang importable)."""
    return importlib.util.find_spec("mujoco_warp") is not None


# The smallest batch at which impl="warp" was measured to train faster than impl="jax"
# (benchmarks/results/throughput_impls_h100.json: 1.31-1.98x on the running jump and the
# backflip at 8192 and 32768 envs on one H100; smaller batches, the flip preset's 128 envs
# among them, were not measured).
WARP_FROM_ENVS = 8192


def default_impl(num_envs: int, num_devices: int = 1) -> str:
    """The MJX implementation a run gets when it names none: "warp" on one CUDA GPU with
    MuJoCo Warp installed and a batch of WARP_FROM_ENVS or more, where it was measured
    faster on every task; "jax" everywhere else (the CPU and test path, several devices,
    small batches), where it is the tested or measured one."""
    if num_envs < WARP_FROM_ENVS or num_devices != 1 or not warp_installed():
        return "jax"
    device = jax.devices()[0]
    version = str(getattr(device.client, "platform_version", "")).lower()
    return "warp" if device.platform == "gpu" and "rocm" not in version else "jax"


def put_model(model: mujoco.MjModel, impl: str) -> mjx.Model:
    """The MJX model for `impl`. For warp, without the solver's iteration-limit warnings:
    the scenes cap the solver's iterations on purpose (DESIGN.md's physics settings), and
    warp would print one line per step for it; contact-buffer overflows still print."""
    model = mjx.put_model(model, impl=impl)
    if impl != "warp":
        return model
    import warp
    from mujoco_warp import OverflowType

    warp.config.quiet = True  # no banner in our output
    warp.config.log_level = warp.LOG_WARNING  # nor a line per kernel module loaded

    quiet = int(OverflowType.ALL & ~(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS))
    return model.replace(opt=model.opt.replace(_impl=model.opt._impl.replace(warn_overflow=quiet)))


def capacity_per_world(model: mujoco.MjModel) -> tuple[int, int]:
    """The contact slots and constraint rows impl="jax" allocates for the model: every
    contact its collision pairs can make, and the rows of all of them and of every joint
    limit. impl="warp" gets as many per world (naconmax, njmax), so neither impl drops a
    contact: warp's own default of 64 rows (16 contacts of 4 pyramid rows) overflowed on
    the platforms, dropping contacts under the robot as it landed."""
    impl = mjx.make_data(mjx.put_model(model))._impl
    return int(impl.contact.dist.shape[0]), int(impl.efc_J.shape[0])


class Env:
    """A quadruped env for one task. Static after construction; `reset`/`step` are pure."""

    def __init__(self, task: Task, config: EnvConfig = EnvConfig(), robot: RobotSpec | None = None):
        config = config.for_task(task)
        config.validate()
        self.task, self.config = task, config
        self.mj_model = load_model(task.scene)
        if abs(self.mj_model.opt.timestep * config.substeps - CONTROL_DT) > 1e-9:
            raise ValueError(
                f"timestep {self.mj_model.opt.timestep} x {config.substeps} substeps is not "
                f"the {CONTROL_DT} s control period"
            )
        self.index = RobotIndex.resolve(self.mj_model, robot or task.robot)
        self._pair_geoms = contact_pair_geoms(self.mj_model, task.contact_pairs)
        if task.assist is not None and not task.contact_pairs:
            raise ValueError(f"task {task.name!r} has an assist but reads no contact pairs")
        self.model = put_model(self.mj_model, config.impl)
        # what impl=warp allocates per world (impl=jax's own counts); benchmarks report them
        self.contacts_per_world, self.rows_per_world = capacity_per_world(self.mj_model)
        self._templates: dict[int | None, mjx.Data] = {}
        rest = mujoco.MjData(self.mj_model)  # the mocap poses the scene file gives
        self._default_mocap = (
            rest.mocap_pos.astype(np.float32),
            rest.mocap_quat.astype(np.float32),
        )
        self._b, self._a = butterworth2(config.filter_cutoff_hz, 1.0 / CONTROL_DT)
        self.command_size = int(np.size(task.command(task.params(jnp.zeros(())))))
        self.action_size = self.index.command.shape[1]
        self.observation_size = sum(n for _, n in self.layout)

    @property
    def action_scale(self) -> float:
        """Rad of joint-target offset per unit of action (the task's unless set)."""
        return self.config.action_scale

    @functools.cached_property
    def layout(self) -> list[tuple[str, int]]:
        return observation_layout(
            self.config.obs, self.command_size, self.index.planar, self.action_size
        )

    @property
    def dt(self) -> float:
        return CONTROL_DT

    # -- pieces

    def data_template(self, nworld: int | None) -> mjx.Data:
        """The Data each control step starts from (its state fields then replaced). For
        impl="warp" it is sized for a batch of `nworld` (the contact list is shared)."""
        if self.config.impl == "jax":
            nworld = None  # one template serves any batch
        elif nworld is None:
            raise ValueError('impl="warp" steps batches only: use reset_batch/step_batch')
        if nworld not in self._templates:
            # Often first asked for inside a jit trace: build concrete arrays, not tracers
            # (the cache outlives the trace).
            with jax.ensure_compile_time_eval():
                self._templates[nworld] = (
                    mjx.make_data(self.model)
                    if nworld is None
                    else mjx.make_data(
                        self.mj_model,
                        impl="warp",
                        naconmax=self.contacts_per_world * nworld,
                        njmax=self.rows_per_world,
                    )
                )
        return self._templates[nworld]

    def _home_joints(self) -> jax.Array:
        return jnp.asarray(self.index.home_qpos[self.index.qpos_joints])

    def _observe(self, robot: RobotState, last_action: jax.Array, params: Params) -> jax.Array:
        return observe(
            robot,
            self._home_joints(),
            last_action,
            self.task.command(params),
            self.config.obs,
            self.index.planar,
            self.index.commanded,
        )

    def _kept_contacts(self, robot: RobotState) -> jax.Array | None:
        """The contact flags the next step's assist reads; None for a task that reads no
        contacts (a zero-size array cannot be checkpointed)."""
        return robot.contacts if len(self._pair_geoms) else None

    def joint_targets(self, action: jax.Array) -> jax.Array:
        """Action in [-1, 1] -> joint position targets, within the joint ranges (for a
        mirrored robot the action drives the right legs and the left ones copy them)."""
        action = jnp.clip(action, -1.0, 1.0)
        offset = jnp.asarray(self.index.command) @ action
        target = self._home_joints() + self.action_scale * offset
        return jnp.clip(target, self.index.joint_low, self.index.joint_high)

    def control(self, filter_state: jax.Array, action: jax.Array) -> tuple[jax.Array, jax.Array]:
        """The action's joint targets through the low-pass filter: (new filter state, ctrl)."""
        return filter_step(self._b, self._a, filter_state, self.joint_targets(action))

    def assist_wrench(self, p: Params, contacts: jax.Array | None) -> jax.Array | None:
        """The task's assistive wrench on the trunk for a step of an episode with params `p`
        that last touched `contacts`; None for a task without assist."""
        return None if self.task.assist is None else self.task.assist(p, contacts)

    # -- API

    def reset(self, key: jax.Array, mu: jax.Array) -> EnvState:
        """A new episode at curriculum value `mu`, near the home pose.

        Needs no forward pass: observations come from qpos/qvel (see `robot_state`).
        """
        params = self.task.params(mu)
        key, kq, kv = jax.random.split(key, 3)
        c, idx = self.config, self.index
        qpos = jnp.asarray(idx.home_qpos)
        command = jnp.asarray(idx.command)  # noise too is mirrored on a mirrored robot
        noise = command @ jax.random.uniform(kq, (self.action_size,), minval=-1.0, maxval=1.0)
        qpos = qpos.at[idx.qpos_joints].add(c.init_joint_noise * noise)
        nroot = self.mj_model.nv - len(idx.qvel_joints)
        kr, kj = jax.random.split(kv)
        qvel = jnp.zeros(self.mj_model.nv)
        qvel = qvel.at[:nroot].set(jax.random.uniform(kr, (nroot,), minval=-1.0, maxval=1.0))
        joint_vel = command @ jax.random.uniform(kj, (self.action_size,), minval=-1.0, maxval=1.0)
        qvel = c.init_vel_noise * qvel.at[idx.qvel_joints].set(joint_vel)
        mocap_pos, mocap_quat = map(jnp.asarray, self._default_mocap)
        if self.task.place_mocap is not None:
            mocap_pos, mocap_quat = self.task.place_mocap(params)
        physics = PhysicsState(
            qpos=qpos,
            qvel=qvel,
            qacc_warmstart=jnp.zeros(self.mj_model.nv),
            mocap_pos=mocap_pos if self.mj_model.nmocap else None,
            mocap_quat=mocap_quat if self.mj_model.nmocap else None,
        )
        robot = robot_state(
            idx, qpos, qvel, jnp.zeros(self.action_size), jnp.zeros(len(self._pair_geoms))
        )
        last_action = jnp.zeros(self.action_size)
        return EnvState(
            physics=physics,
            obs=self._observe(robot, last_action, params),
            filter=filter_rest_state(self._b, self._a, qpos[idx.qpos_joints]),
            last_action=last_action,
            mu=jnp.asarray(mu, jnp.float32),
            contacts=self._kept_contacts(robot),
            memory=self.task.init_memory(),
            steps=jnp.zeros((), jnp.int32),
            episode_return=jnp.zeros(()),
            key=key,
        )

    def physics_step(
        self,
        physics: PhysicsState,
        ctrl: jax.Array,
        wrench: jax.Array | None = None,
        nworld: int | None = None,
    ) -> tuple[PhysicsState, jax.Array, jax.Array]:
        """`substeps` MJX steps at fixed ctrl (and a fixed world-frame `wrench` [6] on the
        trunk, if given). Returns the new state, the actuator forces and which of the
        task's contact pairs touched in any substep (1.0 / 0.0). `nworld`: the size of the
        batch this world steps in (`step_batch`; impl="warp" needs it)."""
        data = self.data_template(nworld).replace(
            qpos=physics.qpos, qvel=physics.qvel, qacc_warmstart=physics.qacc_warmstart, ctrl=ctrl
        )
        if wrench is not None:
            xfrc = data.xfrc_applied.at[self.index.trunk_body].set(wrench)
            data = data.replace(xfrc_applied=xfrc)
        if physics.mocap_pos is not None:
            data = data.replace(mocap_pos=physics.mocap_pos, mocap_quat=physics.mocap_quat)
        pairs = self._pair_geoms

        def substep(_, carry):
            d, touched = carry
            d = mjx.step(self.model, d)
            if len(pairs):  # static: tasks that read no contacts pay nothing for it
                warp = self.config.impl == "warp"
                touched = touched | (
                    touching_warp(d, pairs, nworld) if warp else touching(d, pairs)
                )
            return d, touched

        data, touched = jax.lax.fori_loop(
            0, self.config.substeps, substep, (data, jnp.zeros(len(pairs), bool))
        )
        new = physics.replace(qpos=data.qpos, qvel=data.qvel, qacc_warmstart=data.qacc_warmstart)
        return new, data.actuator_force, touched.astype(jnp.float32)

    def reset_batch(self, keys: jax.Array, mu: jax.Array) -> EnvState:
        """`reset` over a batch: keys [n], mu [n]."""
        return jax.vmap(self.reset, axis_name=ENV_AXIS)(keys, mu)

    def step_batch(
        self, state: EnvState, action: jax.Array, mu: jax.Array
    ) -> tuple[EnvState, StepOutput]:
        """`step` over a batch: state, action [n, ...], mu [n]. Either impl."""
        nworld = action.shape[0]
        step = functools.partial(self.step, nworld=nworld)
        return jax.vmap(step, axis_name=ENV_AXIS)(state, action, mu)

    def step(
        self, state: EnvState, action: jax.Array, mu: jax.Array, nworld: int | None = None
    ) -> tuple[EnvState, StepOutput]:
        """One control step of the episode's task; `mu` is the curriculum's current value,
        which the episode that starts here (if this one ends) is played at. `nworld`: see
        `physics_step` (`step_batch` passes it)."""
        task, idx = self.task, self.index
        action = jnp.clip(action, -1.0, 1.0)
        filt, ctrl = self.control(state.filter, action)
        p = task.params(state.mu)
        wrench = self.assist_wrench(p, state.contacts)
        physics, torque, contacts = self.physics_step(state.physics, ctrl, wrench, nworld)

        diverged = ~(
            jnp.all(jnp.isfinite(physics.qpos))
            & jnp.all(jnp.isfinite(physics.qvel))
            & jnp.all(jnp.abs(physics.qvel) < self.config.max_speed)
        )
        # Keep NaNs out of everything computed below; the env is reset anyway.
        safe = jax.tree.map(lambda new, old: jnp.where(diverged, old, new), physics, state.physics)
        robot = robot_state(
            idx,
            safe.qpos,
            safe.qvel,
            jnp.where(diverged, 0.0, torque),
            jnp.where(diverged, 0.0, contacts),
        )

        reward, terms = task.reward(robot, action, state.last_action, p, state.memory)
        terminated = task.terminated(robot, p) & ~diverged
        reward = jnp.where(diverged, 0.0, reward - terminated * task.penalty(robot, p))
        terms = {k: jnp.where(diverged, 0.0, v) for k, v in terms.items()}
        memory = task.update_memory(state.memory, robot, p)
        steps = state.steps + 1
        truncated = (steps >= task.episode_length) | diverged
        done = terminated | truncated
        episode_return = state.episode_return + reward

        key, reset_key = jax.random.split(state.key)
        continued = EnvState(
            physics=safe,
            obs=self._observe(robot, action, p),
            filter=filt,
            last_action=action,
            mu=state.mu,
            contacts=self._kept_contacts(robot),
            memory=memory,
            steps=steps,
            episode_return=episode_return,
            key=key,
        )
        fresh = self.reset(reset_key, mu)
        new_state = jax.tree.map(lambda f, c: jnp.where(done, f, c), fresh, continued)
        out = StepOutput(
            reward=reward,
            terminated=terminated,
            truncated=truncated & ~terminated,
            diverged=diverged,
            done=done,
            episode_return=episode_return,
            episode_length=steps,
            episode_mu=state.mu,
            success=task.success(memory, robot, p, terminated) & ~diverged,
            episode_stats=task.episode_stats(memory),
            terms=terms,
        )
        return new_state, out
