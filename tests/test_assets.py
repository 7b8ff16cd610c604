"""CPU tests for the shipped Go1 MJCF (assets/go1.xml), the flat scene and the skill scenes.

Covers the model facts the trainer relies on (sizes, names, ranges, mass),
that the `home` keyframe stands in MuJoCo C, that contacts come only from the
scene's explicit pairs, and that MJX reproduces MuJoCo C on this model.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

jax.config.update("jax_enable_x64", False)

ASSETS = Path(__file__).parents[1] / "assets"
SCENE = ASSETS / "scene_flat.xml"

LEGS = ("FR", "FL", "RR", "RL")
JOINT_KINDS = ("abduction", "hip", "knee")
ACTUATOR_NAMES = tuple(f"{leg}_{kind}" for leg in LEGS for kind in JOINT_KINDS)
JOINT_RANGES = {
    "abduction": (-0.863, 0.863),
    "hip": (-0.686, 4.501),
    "knee": (-2.818, -0.888),
}
FORCE_LIMITS = {"abduction": 23.7, "hip": 23.7, "knee": 35.55}
HOME_LEG = {"FR": -0.1, "FL": 0.1, "RR": -0.1, "RL": 0.1}

SUBSTEPS = 4  # physics steps per control step (400 Hz physics, 100 Hz control)
N_CONTROL = 100  # 1 s


def _load(iterations=None, ls_iterations=None):
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    if iterations is not None:
        m.opt.iterations = iterations
    if ls_iterations is not None:
        m.opt.ls_iterations = ls_iterations
    return m


def _home_data(m):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    return d


def _trunk_z_axis_up(d):
    return d.body("trunk").xmat.reshape(3, 3)[2, 2]


def _noisy_ctrls(m, seed=0, scale=0.3):
    rng = np.random.default_rng(seed)
    lo, hi = m.actuator_ctrlrange.T
    ctrl = m.key("home").ctrl + scale * rng.standard_normal((N_CONTROL, m.nu))
    return np.clip(ctrl, lo, hi).astype(np.float32)


def _rollout_c(m, ctrls):
    """Trunk position after each control step, MuJoCo C."""
    d = _home_data(m)
    out = np.empty((len(ctrls), 3))
    for i, c in enumerate(ctrls):
        d.ctrl[:] = c
        for _ in range(SUBSTEPS):
            mujoco.mj_step(m, d)
        out[i] = d.qpos[:3]
    return out


def _make_mjx_rollout(m):
    """Jitted MJX rollout: ctrls (N, nu) -> trunk positions (N, 3)."""
    mx = mjx.put_model(m)
    dx0 = mjx.put_data(m, _home_data(m))

    def control_step(dx, ctrl):
        dx = dx.replace(ctrl=ctrl)

        def physics_step(dx, _):
            return mjx.step(mx, dx), None

        dx, _ = jax.lax.scan(physics_step, dx, None, length=SUBSTEPS)
        return dx, dx.qpos[:3]

    @jax.jit
    def rollout(ctrls):
        _, trunk_pos = jax.lax.scan(control_step, dx0, ctrls)
        return trunk_pos

    return lambda ctrls: np.asarray(rollout(jnp.asarray(ctrls, jnp.float32)))


@pytest.fixture(scope="module")
def model():
    return _load()


@pytest.fixture(scope="module")
def mjx_rollout(model):
    """MJX rollout with the shipped solver settings (compiled once)."""
    return _make_mjx_rollout(model)


@pytest.fixture(scope="module")
def converged_model():
    """Same scene, but the constraint solver run to convergence."""
    return _load(iterations=10, ls_iterations=10)


@pytest.fixture(scope="module")
def mjx_rollout_converged(converged_model):
    return _make_mjx_rollout(converged_model)


# --------------------------------------------------------------------------
# Model facts
# --------------------------------------------------------------------------


def test_model_sizes(model):
    assert (model.nq, model.nv, model.nu) == (19, 18, 12)
    assert model.opt.timestep == pytest.approx(0.0025)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert model.jnt_type[model.joint("root").id] == mujoco.mjtJoint.mjJNT_FREE
    assert model.body("trunk").id == model.jnt_bodyid[model.joint("root").id]
    for name in ("trunk", "floor", *(f"{leg}_foot" for leg in LEGS)):
        model.geom(name)  # raises KeyError if missing
    for name in ("imu", *(f"{leg}_foot" for leg in LEGS)):
        model.site(name)
    assert model.camera("track").mode == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (640, 480)


def test_robot_spec_trunk_box_matches_the_model(model):
    """posture.trunk_clearance and the tasks' "past the obstacle" use the spec's numbers."""
    from mjx_skills.robot import GO1, GO1_PLANAR

    trunk = model.geom(GO1.trunk_geom)
    assert trunk.type[0] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(trunk.size, GO1.trunk_half_sizes)
    assert GO1_PLANAR.trunk_half_sizes == GO1.trunk_half_sizes  # the same trunk body file
    for leg in ("FR", "FL", "RR", "RL"):  # the hips, ahead of and behind the centre
        sign = 1.0 if leg[0] == "F" else -1.0
        assert model.body(f"{leg}_hip").pos[0] == pytest.approx(sign * GO1.hip_offset_x)


def test_actuators_and_joints(model):
    names = tuple(model.actuator(i).name for i in range(model.nu))
    assert names == ACTUATOR_NAMES
    # Hinge joints follow the same FR, FL, RR, RL order as the actuators.
    hinge_names = tuple(model.joint(i).name for i in range(1, model.njnt))
    assert hinge_names == ACTUATOR_NAMES
    for i, name in enumerate(ACTUATOR_NAMES):
        kind = name.split("_")[1]
        jnt = model.joint(name)
        assert model.actuator_trnid[i, 0] == jnt.id
        assert model.jnt_limited[jnt.id]
        np.testing.assert_allclose(jnt.range, JOINT_RANGES[kind])
        np.testing.assert_allclose(model.actuator_ctrlrange[i], JOINT_RANGES[kind])
        assert model.actuator_ctrllimited[i] and model.actuator_forcelimited[i]
        limit = FORCE_LIMITS[kind]
        np.testing.assert_allclose(model.actuator_forcerange[i], (-limit, limit))
        # Position servo: force = kp * (ctrl - qpos).
        assert model.actuator_gainprm[i, 0] == pytest.approx(35.0)
        assert model.actuator_biasprm[i, 1] == pytest.approx(-35.0)
        dof = jnt.dofadr[0]
        assert model.dof_damping[dof] == pytest.approx(0.5)
        assert model.dof_armature[dof] == pytest.approx(0.005)
        expected_fl = 1.0 if kind == "knee" else 0.3
        assert model.dof_frictionloss[dof] == pytest.approx(expected_fl)


def test_mass(model):
    total = model.body_subtreemass[0]
    assert 12.0 < total < 13.5
    assert model.body("trunk").mass[0] == pytest.approx(5.204)
    for leg in LEGS:
        assert model.body(f"{leg}_hip").mass[0] == pytest.approx(0.68)
        assert model.body(f"{leg}_thigh").mass[0] == pytest.approx(1.009)
        assert model.body(f"{leg}_calf").mass[0] == pytest.approx(0.196)


def test_home_keyframe(model):
    key = model.key("home")
    expected_legs = np.array([[HOME_LEG[leg], 0.9, -1.8] for leg in LEGS]).ravel()
    np.testing.assert_allclose(key.qpos[3:7], [1, 0, 0, 0])
    np.testing.assert_allclose(key.qpos[7:], expected_legs)
    np.testing.assert_allclose(key.ctrl, expected_legs)
    # The feet touch the floor: sphere bottoms within 3 mm of z = 0.
    d = _home_data(model)
    for leg in LEGS:
        g = model.geom(f"{leg}_foot")
        bottom = d.geom(g.id).xpos[2] - g.size[0]
        assert abs(bottom) < 3e-3, (leg, bottom)


def test_robot_file_loads_alone():
    m = mujoco.MjModel.from_xml_path(str(ASSETS / "go1.xml"))
    assert (m.nq, m.nv, m.nu, m.npair) == (19, 18, 12, 0)


def test_only_declared_contacts(model):
    assert model.npair == 5
    assert not model.geom_contype.any()
    assert not model.geom_conaffinity.any()
    floor = model.geom("floor").id
    partners = {"trunk", *(f"{leg}_foot" for leg in LEGS)}
    got = set()
    for i in range(model.npair):
        g1, g2 = model.pair_geom1[i], model.pair_geom2[i]
        assert floor in (g1, g2)
        got.add(model.geom(g2 if g1 == floor else g1).name)
        assert model.pair_dim[i] == 3
        np.testing.assert_allclose(model.pair_friction[i], [0.8, 0.8, 0.005, 0.0001, 0.0001])
    assert got == partners
    # At the home pose exactly the four feet are in contact.
    d = _home_data(model)
    assert {model.geom(d.contact[i].geom2).name for i in range(d.ncon)} == {
        f"{leg}_foot" for leg in LEGS
    }


# --------------------------------------------------------------------------
# Dynamics
# --------------------------------------------------------------------------


def test_standing_mujoco_c(model):
    d = _home_data(model)
    d.ctrl[:] = model.key("home").ctrl
    n_steps = round(2.0 / model.opt.timestep)
    for _ in range(n_steps):
        mujoco.mj_step(model, d)
        assert 0.2 < d.qpos[2] < 0.33
        assert _trunk_z_axis_up(d) > 0.95
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    # It has come to rest.
    assert np.abs(d.qvel).max() < 0.05


def test_mjx_matches_c_standing(model, mjx_rollout):
    ctrls = np.tile(model.key("home").ctrl, (N_CONTROL, 1)).astype(np.float32)
    c = _rollout_c(model, ctrls)
    x = mjx_rollout(ctrls)
    assert np.isfinite(x).all()
    np.testing.assert_allclose(x, c, atol=2e-3)


def test_mjx_matches_c_random_ctrl(model, mjx_rollout):
    """Shipped solver settings (1 Newton iteration) under random excitation.

    With a single solver iteration, MuJoCo C and MJX take slightly different
    unconverged steps (their line searches differ), and the random-ctrl
    stumbling amplifies it: they drift apart by a few cm over 1 s. The bounds
    here catch explosions and gross mismatches; the converged test below
    checks the physics tightly.
    """
    ctrls = _noisy_ctrls(model)
    c = _rollout_c(model, ctrls)
    x = mjx_rollout(ctrls)
    assert np.isfinite(x).all()
    assert x[:, 2].max() < 0.5
    assert x[:, 2].min() > 0.05
    assert np.abs(x[:, 2] - c[:, 2]).max() < 0.05
    assert np.abs(x[:, :2] - c[:, :2]).max() < 0.15


def test_mjx_matches_c_random_ctrl_converged(converged_model, mjx_rollout_converged):
    """With the solver converged, MJX and MuJoCo C agree to sub-mm."""
    ctrls = _noisy_ctrls(converged_model)
    c = _rollout_c(converged_model, ctrls)
    x = mjx_rollout_converged(ctrls)
    assert np.isfinite(x).all()
    assert x[:, 2].max() < 0.5
    assert np.abs(x[:, 2] - c[:, 2]).max() < 0.005
    assert np.abs(x[:, :2] - c[:, :2]).max() < 0.01


# --------------------------------------------------------------------------
# The skill scenes: MJX against MuJoCo C where the robot meets their bodies
# --------------------------------------------------------------------------

SCENE_BODIES = {
    # scene: (mocap positions or None for the MJCF's, start x, the geom it must touch)
    "scene_obstacle.xml": ([[1.6, 0.0, -0.3]], 1.2, "obstacle"),  # a 0.2 m box
    "scene_wall.xml": (None, 1.1, "wall"),  # the vertical wall
    "scene_platforms.xml": ([[1.6, 0.0, -0.25], [7.0, 0.0, 0.0]], 1.05, "step"),
}


@pytest.mark.parametrize("scene", sorted(SCENE_BODIES))
def test_mjx_matches_c_against_scene_bodies(scene):
    """The robot, standing, slides at 1.5 m/s into the scene's obstacle, wall or step;
    with the solver converged, MJX and C agree on the trunk's path to a few mm."""
    mocap, x0, body = SCENE_BODIES[scene]
    m = mujoco.MjModel.from_xml_path(str(ASSETS / scene))
    m.opt.iterations, m.opt.ls_iterations = 10, 10
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    if mocap is not None:
        d.mocap_pos[:] = mocap
    d.qpos[0], d.qvel[0] = x0, 1.5
    mujoco.mj_forward(m, d)
    mx, dx0 = mjx.put_model(m), mjx.put_data(m, d)
    ctrl = m.key("home").ctrl.astype(np.float32)
    z = 1 if m.nq == 15 else 2  # the planar robot's qpos is (x, z, pitch, joints)
    n = 40
    c, touched = np.empty((n, 2)), False
    body_geom = m.geom(body).id
    for i in range(n):
        d.ctrl[:] = ctrl
        for _ in range(SUBSTEPS):
            mujoco.mj_step(m, d)
            touched |= any(body_geom in (k.geom1, k.geom2) for k in d.contact[: d.ncon])
        c[i] = d.qpos[0], d.qpos[z]

    def control_step(dx, _):
        dx = dx.replace(ctrl=jnp.asarray(ctrl))
        dx = jax.lax.fori_loop(0, SUBSTEPS, lambda _, x: mjx.step(mx, x), dx)
        return dx, jnp.stack([dx.qpos[0], dx.qpos[z]])

    _, x = jax.jit(lambda d0: jax.lax.scan(control_step, d0, None, length=n))(dx0)
    assert touched, f"the robot never reached the {body}"
    assert np.isfinite(np.asarray(x)).all()
    np.testing.assert_allclose(np.asarray(x), c, atol=0.01)
