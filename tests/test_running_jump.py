"""Running jump on the CPU: the guiding spline, the obstacle following mu, reward-term
signs on hand-built states, the success detector on synthetic trajectories, and the
obstacle contacts the env reports against MuJoCo C's own contact list.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import c_touching_pairs, env_touching_pairs, hand_robot

from mjx_skills.env import Env, EnvConfig
from mjx_skills.robot import RobotState
from mjx_skills.spline import ClampedSpline
from mjx_skills.tasks import TASKS, get_task, running_jump, task_options

DT = 0.01
RJ = running_jump
N_CONTACTS = len(RJ.OBSTACLE_PAIRS) + len(RJ.FOOT_FLOOR_PAIRS)
TRUNK_TOUCHED = jnp.array([True, False, False])  # a memory's touched_parts: touched earlier


def robot(**kw) -> RobotState:
    return hand_robot(n_contacts=N_CONTACTS, **kw)


def parts(r, mu=1.0, **memory):
    """The weighted reward terms of state `r`, with the episode's memory so far (`memory`:
    fields to set on a fresh one, e.g. passed=True)."""
    p = RJ.TASK.params(jnp.float32(mu))
    m = RJ.TASK.init_memory().replace(**{k: jnp.asarray(v) for k, v in memory.items()})
    _, terms = RJ.TASK.reward(r, jnp.zeros(12), jnp.zeros(12), p, m)
    return {k: float(v) for k, v in terms.items()}


# --- spline and curriculum -------------------------------------------------------------


def test_spline_passes_through_its_knots_and_joins_the_flat_with_zero_slope():
    s = ClampedSpline.through([-1.0, -0.3, 0.0, 0.5, 1.2])
    z = jnp.asarray([0.2, 0.5, 0.7, 0.4, 0.3])
    np.testing.assert_allclose([float(s(z, x)) for x in s.x], z, atol=1e-6)
    slope = jax.grad(lambda x: s(z, x))
    assert abs(float(slope(-1.0 + 1e-3))) < 2e-3 and abs(float(slope(1.2 - 1e-3))) < 2e-3
    assert float(s(z, -5.0)) == pytest.approx(0.2) and float(s(z, 5.0)) == pytest.approx(0.3)
    flat = jnp.full(5, 0.28)  # equal knots: a flat line, no overshoot
    np.testing.assert_allclose([float(s(flat, x)) for x in np.linspace(-2, 2, 9)], 0.28, atol=1e-6)


def test_spline_rejects_unordered_knots():
    with pytest.raises(ValueError, match="increasing"):
        ClampedSpline.through([0.0, 0.0, 1.0])


def test_guide_follows_the_obstacle_height():
    centre = RJ.OBSTACLE_X
    for h in (0.1, 0.25, 0.40, 0.55):
        peak = float(RJ.guide_height(jnp.float32(h), jnp.float32(centre)))
        assert peak == pytest.approx(h + RJ.JUMP_CLEARANCE, abs=1e-5)
        assert float(RJ.guide_height(jnp.float32(h), jnp.float32(0.0))) == pytest.approx(0.28)
    for h in (-0.05, 0.0, 0.03):  # too low to need a jump: the guide stays at running height
        xs = jnp.linspace(0.0, 3.0, 31)
        heights = jax.vmap(lambda x, h=h: RJ.guide_height(jnp.float32(h), x))(xs)
        np.testing.assert_allclose(heights, RJ.RUN_HEIGHT, atol=1e-5)


@pytest.mark.parametrize("mu, height", [(0.0, -0.05), (0.5, 0.175), (1.0, 0.40)])
def test_obstacle_height_follows_mu(mu, height):
    p = RJ.TASK.params(jnp.float32(mu))
    assert float(p.obstacle_height) == pytest.approx(height, abs=1e-6)
    assert float(RJ.TASK.curriculum.value(jnp.float32(mu))) == pytest.approx(height, abs=1e-6)
    pos, quat = RJ.place_obstacle(p)
    top = float(pos[0, 2]) + RJ.OBSTACLE_HALF_SIZE[2]
    assert top == pytest.approx(height, abs=1e-6)
    np.testing.assert_allclose(quat, [[1, 0, 0, 0]])
    assert float(RJ.TASK.command(p)[0]) == pytest.approx(height, abs=1e-6)


def test_target_height_is_an_option():
    assert task_options("running_jump") == {
        "obstacle_height": 0.40,
        "touch_cost": RJ.TOUCH_COST,
        "contact_cost": RJ.CONTACT_COST,
        "touch_ends": 1.0,
        "rear_guide_weight": RJ.REAR_GUIDE_WEIGHT,
        "guide_weight": RJ.GUIDE_WEIGHT,
    }
    task = get_task("running_jump", {"obstacle_height": 0.5})
    assert float(task.params(jnp.float32(1.0)).obstacle_height) == pytest.approx(0.5)
    assert "0.5 m" in task.description
    with pytest.raises(ValueError, match="no option 'height'"):
        get_task("running_jump", {"height": 0.5})
    with pytest.raises(ValueError, match="obstacle_height must be in"):
        get_task("running_jump", {"obstacle_height": -0.1})
    with pytest.raises(ValueError, match="no option"):
        get_task("backflip", {"obstacle_height": 0.5})


def test_registered_with_its_curriculum():
    s = TASKS["running_jump"].summary()
    assert s["curriculum"] == "environment-driven: obstacle height -0.05 -> 0.4 m"
    assert s["scene"] == "scene_obstacle.xml"
    assert (s["threshold"], s["step"]) == (RJ.THRESHOLD, RJ.STEP)


# --- reward terms ----------------------------------------------------------------------


def test_running_forward_earns_and_backward_costs():
    assert parts(robot(vx=2.0))["forward_velocity"] == pytest.approx(2.0 * DT)
    assert parts(robot(vx=-1.0))["forward_velocity"] == pytest.approx(-1.0 * DT)
    assert parts(robot(vx=9.0))["forward_velocity"] == pytest.approx(RJ.MAX_SPEED * DT)


def test_deviation_from_the_guide_is_penalised_quadratically():
    on = robot(x=RJ.OBSTACLE_X, z=0.40 + RJ.JUMP_CLEARANCE)
    assert parts(on)["trajectory_deviation_l2"] == pytest.approx(0.0, abs=1e-9)
    low = robot(x=RJ.OBSTACLE_X, z=0.40 + RJ.JUMP_CLEARANCE - 0.1)  # 10 cm under the guide
    assert parts(low)["trajectory_deviation_l2"] == pytest.approx(-20.0 * 0.01 * DT, rel=1e-3)
    # at mu = 0 there is no obstacle: running at running height costs nothing there
    assert parts(robot(x=RJ.OBSTACLE_X, z=0.28), mu=0.0)["trajectory_deviation_l2"] == (
        pytest.approx(0.0, abs=1e-9)
    )


def test_the_guide_weight_is_an_option():
    low = robot(x=RJ.OBSTACLE_X, z=0.40 + RJ.JUMP_CLEARANCE - 0.1)  # 10 cm under the guide
    heavy = get_task("running_jump", {"guide_weight": 60.0})
    assert term_of(heavy, low, "trajectory_deviation_l2") == pytest.approx(
        -60.0 * 0.01 * DT, rel=1e-3
    )
    off = get_task("running_jump", {"guide_weight": 0.0})
    p, m = off.params(jnp.float32(1.0)), off.init_memory()
    _, terms = off.reward(low, jnp.zeros(12), jnp.zeros(12), p, m)
    assert "trajectory_deviation_l2" not in terms  # a zero weight leaves the term out
    with pytest.raises(ValueError, match="guide_weight must be in"):
        get_task("running_jump", {"guide_weight": -1.0})


def test_the_rear_guide_term_wants_the_trunk_pitched_with_the_guide():
    """Over the obstacle's peak a level trunk has its hind hips on the guide; past the peak,
    where the guide falls, the nose must go down for them to stay on it; off by default."""
    rear = get_task("running_jump", {"rear_guide_weight": 40.0})

    def cost(r) -> float:
        return term_of(rear, r, "rear_trajectory_deviation_l2")

    peak = 0.40 + RJ.JUMP_CLEARANCE
    hip = RJ.GO1.hip_offset_x
    level = robot(x=RJ.OBSTACLE_X + hip, z=peak)  # the hind hips right over the obstacle
    np.testing.assert_allclose(RJ.rear_point(level), [RJ.OBSTACLE_X, 0.0, peak], atol=1e-6)
    assert cost(level) == pytest.approx(0.0, abs=1e-7)
    # nose up 40 deg there: the hind hips 0.188 sin 40 = 12 cm under the guide
    nose_up = robot(x=RJ.OBSTACLE_X + hip, z=peak, pitch=-np.radians(40.0))
    drop = hip * np.sin(np.radians(40.0))
    assert RJ.rear_point(nose_up)[2] == pytest.approx(peak - drop, abs=1e-6)
    rear_x = float(RJ.rear_point(nose_up)[0])
    off = peak - drop - float(RJ.guide_height(0.40, rear_x))
    assert cost(nose_up) == pytest.approx(-40.0 * off**2 * DT, rel=1e-4)
    assert cost(nose_up) < -40.0 * 0.1**2 * DT  # more than 10 cm off
    # a trunk on the falling guide: nose down costs less than level or nose up
    x = RJ.OBSTACLE_X + 0.45
    z = float(RJ.guide_height(0.40, x))
    costs = [cost(robot(x=x, z=z, pitch=np.radians(deg))) for deg in (30.0, 0.0, -30.0)]
    assert costs[0] > costs[1] > costs[2]
    assert "rear_trajectory_deviation_l2" not in parts(nose_up)  # the default leaves it out
    with pytest.raises(ValueError, match="rear_guide_weight must be in"):
        get_task("running_jump", {"rear_guide_weight": -1.0})


def test_touching_the_obstacle_is_penalised_and_the_floor_is_not():
    assert parts(robot())["obstacle_contact"] == 0.0
    for k in range(len(RJ.OBSTACLE_PAIRS)):  # trunk, any foot, any calf
        assert parts(robot(contacts=[k]))["obstacle_contact"] == pytest.approx(-10.0 * DT)
    feet_down = range(len(RJ.OBSTACLE_PAIRS), N_CONTACTS)
    assert parts(robot(contacts=feet_down))["obstacle_contact"] == 0.0


@pytest.mark.parametrize("mu, counts", [(0.0, False), (0.1, False), (0.12, True), (1.0, True)])
def test_an_obstacle_below_the_floor_cannot_be_touched(mu, counts):
    # tops at -0.05, -0.005, +0.004 and 0.40 m: under the floor, a foot sunk into it
    # reaches the obstacle, which is neither a cost nor a touch nor a reason to end
    sunk = robot(contacts=[1, *FEET])
    terms = parts(sunk, mu=mu)
    assert terms["obstacle_contact"] == pytest.approx(-10.0 * DT * counts)
    assert terms["obstacle_first_contact"] == pytest.approx(-RJ.TOUCH_COST * counts)
    p = RJ.TASK.params(jnp.float32(mu))
    m = RJ.TASK.update_memory(RJ.TASK.init_memory(), sunk, p)
    assert bool(m.touched) == counts
    assert bool(RJ.TASK.terminated(sunk, p)) == counts  # touch_ends is the default


def test_only_the_first_contact_with_the_obstacle_costs_the_touch():
    def first(r, **memory):
        return parts(r, **memory)["obstacle_first_contact"]

    assert first(robot()) == 0.0
    for k in range(len(RJ.OBSTACLE_PAIRS)):  # trunk, any foot, any calf: 1 once
        assert first(robot(contacts=[k])) == pytest.approx(-1.0)
    # later contacts: per step only
    assert first(robot(contacts=[0]), touched_parts=TRUNK_TOUCHED) == 0.0
    feet_down = range(len(RJ.OBSTACLE_PAIRS), N_CONTACTS)
    assert first(robot(contacts=feet_down)) == 0.0


def term_of(task, r, name, **memory) -> float:
    """One weighted reward term of `task` (built with options) at mu = 1: 0.0 where its
    weight is zero (a zero weight logs no term)."""
    p, m = task.params(jnp.float32(1.0)), task.init_memory().replace(**memory)
    _, terms = task.reward(r, jnp.zeros(12), jnp.zeros(12), p, m)
    return float(terms.get(name, 0.0))


def test_the_touch_cost_is_an_option():
    def first(task, r):
        return term_of(task, r, "obstacle_first_contact")

    touch = robot(contacts=[1])  # a front foot on the obstacle
    assert first(get_task("running_jump", {"touch_cost": 2.5}), touch) == pytest.approx(-2.5)
    assert first(get_task("running_jump", {"touch_cost": 0.0}), touch) == 0.0
    assert parts(touch)["obstacle_contact"] == pytest.approx(-10.0 * DT)  # per step: kept
    with pytest.raises(ValueError, match="touch_cost must be in"):
        get_task("running_jump", {"touch_cost": -1.0})


def test_the_contact_cost_per_step_is_an_option():
    touch = robot(contacts=[5])  # a calf on the obstacle, after the first contact
    costly = get_task("running_jump", {"contact_cost": 30.0})
    assert term_of(costly, touch, "obstacle_contact", touched_parts=TRUNK_TOUCHED) == pytest.approx(
        -30.0 * DT
    )
    free = get_task("running_jump", {"contact_cost": 0.0})
    assert term_of(free, touch, "obstacle_contact", touched_parts=TRUNK_TOUCHED) == 0.0
    assert term_of(free, touch, "obstacle_first_contact") == pytest.approx(-1.0)  # kept
    with pytest.raises(ValueError, match="contact_cost must be in"):
        get_task("running_jump", {"contact_cost": -1.0})


def test_standing_upright_pays_only_once_past_the_obstacle():
    def upright(r, **memory):
        return parts(r, **memory)["upright_after_passing"]

    assert upright(robot(x=FAR)) == 0.0  # the run-up earns none
    assert upright(robot(x=FAR), passed=True) == pytest.approx(1.0 * DT)  # level: full weight
    tilted = robot(x=FAR, pitch=np.radians(20.0))  # half at 20 deg, ~0 on its back
    assert upright(tilted, passed=True) == pytest.approx(0.5 * DT, rel=1e-3)
    assert upright(robot(x=FAR, pitch=np.pi), passed=True) == pytest.approx(0.0, abs=1e-6)


def test_termination():
    p = RJ.TASK.params(jnp.float32(1.0))
    assert not bool(RJ.TASK.terminated(robot(), p))
    assert bool(RJ.TASK.terminated(robot(z=0.05), p))  # trunk on the ground
    assert bool(RJ.TASK.terminated(robot(pitch=1.2), p))  # tipped over
    assert bool(RJ.TASK.terminated(robot(y=1.2), p))  # left the lane, around the obstacle
    assert float(p.termination_penalty) == RJ.TERMINATION_PENALTY
    assert float(RJ.TASK.penalty(robot(z=0.05), p)) == RJ.TERMINATION_PENALTY
    goes_on = get_task("running_jump", {"touch_ends": 0.0})
    assert not bool(goes_on.terminated(robot(contacts=[1]), goes_on.params(jnp.float32(1.0))))


def test_a_touch_ends_the_episode_at_the_touch_cost_alone():
    task = RJ.TASK  # touch_ends is the default
    p = task.params(jnp.float32(1.0))
    touch = robot(contacts=[1])  # a front foot on the 0.40 m obstacle, standing
    assert bool(task.terminated(touch, p)) and float(task.penalty(touch, p)) == 0.0
    assert term_of(task, touch, "obstacle_first_contact") == pytest.approx(-RJ.TOUCH_COST)
    fallen = robot(z=0.05, contacts=[1])  # down on it: a fall, with the fall's cost
    assert bool(task.terminated(fallen, p))
    assert float(task.penalty(fallen, p)) == RJ.TERMINATION_PENALTY
    assert not bool(task.terminated(robot(contacts=range(len(RJ.OBSTACLE_PAIRS), N_CONTACTS)), p))
    with pytest.raises(ValueError, match="touch_ends must be 0 or 1"):
        get_task("running_jump", {"touch_ends": 0.5})


# --- success on synthetic trajectories ---------------------------------------------------

FEET = tuple(range(len(RJ.OBSTACLE_PAIRS), N_CONTACTS))
FAR = RJ.OBSTACLE_X + RJ.OBSTACLE_HALF_SIZE[0] + 0.125  # trunk centre with its rear past


def play(states, terminated_at_end=False):
    task, p = RJ.TASK, RJ.TASK.params(jnp.float32(1.0))
    m = task.init_memory()
    for r in states:
        m = task.update_memory(m, r, p)
    return bool(task.success(m, states[-1], p, jnp.asarray(terminated_at_end))), m


def jump(contact_at=None, land_pitch=0.0, after=120):
    """Run up, fly over the obstacle along the guide, land and run on."""
    states = []
    for i, x in enumerate(np.linspace(0.0, FAR + 0.3, 80)):
        z = float(RJ.guide_height(jnp.float32(0.40), jnp.float32(x)))
        on_ground = x < RJ.OBSTACLE_X - 0.9 or x > RJ.OBSTACLE_X + 0.9
        c = list(FEET if on_ground else ())
        if contact_at == i:
            c.append(3)  # a rear foot clips the obstacle
        states.append(robot(x=float(x), z=z, vx=2.5, contacts=c))
    x = FAR + 0.3
    for _ in range(after):
        x += 0.025
        states.append(robot(x=x, z=0.28, vx=2.5, pitch=land_pitch, contacts=FEET))
    return states


def test_a_clean_jump_counts():
    ok, m = play(jump())
    assert ok and bool(m.passed) and bool(m.landed) and not bool(m.touched)


def test_touching_the_obstacle_is_not_a_clearance():
    ok, m = play(jump(contact_at=45))
    assert not ok and bool(m.passed) and bool(m.touched)


def test_the_stats_name_the_part_that_touched():
    stats = lambda states: {  # noqa: E731
        k: float(v) for k, v in RJ.TASK.episode_stats(play(states)[1]).items()
    }
    clean = stats(jump())
    assert clean["touched_obstacle"] == 0.0
    assert [clean[f"touched_by_{part}"] for part in RJ.TOUCHING_PARTS] == [0.0, 0.0, 0.0]
    clipped = stats(jump(contact_at=45))  # a rear foot
    assert clipped["touched_obstacle"] == 1.0
    assert (clipped["touched_by_trunk"], clipped["touched_by_front_legs"]) == (0.0, 0.0)
    assert clipped["touched_by_hind_legs"] == 1.0
    p = RJ.TASK.params(jnp.float32(1.0))
    by_pair = {  # each obstacle pair's touch, alone, names its part
        name: RJ.obstacle_contact_by_part(robot(contacts=[k]), p).tolist()
        for k, name in enumerate(RJ.OBSTACLE_PAIRS)
    }
    assert by_pair["trunk_obstacle"] == [True, False, False]
    assert by_pair["FL_calf_obstacle"] == by_pair["FR_foot_obstacle"] == [False, True, False]
    assert by_pair["RL_foot_obstacle"] == by_pair["RR_calf_obstacle"] == [False, False, True]
    assert RJ.PART_MASKS.sum(0).tolist() == [1] * len(RJ.OBSTACLE_PAIRS)  # each pair one part
    under = RJ.TASK.params(jnp.float32(0.0))  # a top under the floor: nothing touches it
    assert not RJ.obstacle_contact_by_part(robot(contacts=[0, 3]), under).any()


def test_landing_needs_a_second_on_the_feet():
    assert not play(jump(after=90))[0]  # 0.9 s after landing
    assert not play(jump(land_pitch=0.6))[0]  # landed nose-down, never upright
    assert not play(jump(), terminated_at_end=True)[0]


def test_stopping_before_the_obstacle_does_not_count():
    states = [robot(x=1.2, z=0.28, contacts=FEET) for _ in range(300)]
    ok, m = play(states)
    assert not ok and not bool(m.passed)


# --- the env: obstacle placement and contacts, against MuJoCo C ------------------------


@pytest.fixture(scope="module")
def env():
    return Env(RJ.TASK, EnvConfig(init_joint_noise=0.0, init_vel_noise=0.0))


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


def placed(env, mu: float, x: float):
    """A reset state at mu with the trunk moved to forward position x (m), at rest."""
    state = jax.jit(env.reset)(jax.random.PRNGKey(0), jnp.float32(mu))
    qpos = state.physics.qpos.at[0].set(x)
    return state.replace(physics=state.physics.replace(qpos=qpos))


# The hurdle's faces are at x = 1.575 and 1.625 m. With the trunk at 1.40 the front feet
# and calves are in it, at 1.62 the trunk alone; at 1.48-1.52 the front calves pass
# through it, which MuJoCo C's capsule-box test misses (next test).
ON_OBSTACLE = {1.40: {"FR_foot", "FL_foot", "FR_calf", "FL_calf"}, 1.62: {"trunk"}}


@pytest.mark.parametrize("mu, x", [(1.0, 1.40), (1.0, 1.62), (0.0, 1.40), (1.0, 0.0)])
def test_env_reports_the_contacts_mujoco_c_finds(env, step, mu, x):
    state = placed(env, mu, x)
    top = float(state.physics.mocap_pos[0, 2]) + RJ.OBSTACLE_HALF_SIZE[2]
    assert top == pytest.approx(float(RJ.TASK.curriculum.value(mu)), abs=1e-6)
    ctrl = jnp.asarray(env.index.home_ctrl)  # zero action from rest: the home targets
    got = env_touching_pairs(env, state.physics, ctrl)
    p = state.physics
    assert got == c_touching_pairs(env, p.qpos, ctrl, p.mocap_pos, p.mocap_quat)
    _, out = step(state, jnp.zeros(12), jnp.float32(mu))
    on_obstacle = {n.removesuffix("_obstacle") for n in got if n.endswith("_obstacle")}
    expected = ON_OBSTACLE.get(x, set()) if mu == 1.0 else set()
    assert on_obstacle == expected
    assert float(out.terms["obstacle_contact"]) == pytest.approx(-10.0 * DT * bool(expected))
    if not expected:
        assert set(RJ.FOOT_FLOOR_PAIRS) <= got


def calf_depth_in_obstacle(env, qpos, mocap_pos, calf: str) -> float:
    """How deep (m) the calf capsule reaches into the obstacle box, from the geometry
    alone: the box's signed distance at 2001 points along the capsule's segment, less
    its radius (negative: penetrating)."""
    import mujoco

    m = env.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.mocap_pos[:] = np.asarray(qpos), np.asarray(mocap_pos)
    mujoco.mj_kinematics(m, d)
    g, box = m.geom(calf), m.geom("obstacle")
    axis = d.geom_xmat[g.id].reshape(3, 3)[:, 2] * g.size[1]
    s = np.linspace(-1.0, 1.0, 2001)[:, None]
    points = d.geom_xpos[g.id] + s * axis - d.geom_xpos[box.id]  # the box is not rotated
    q = np.abs(points) - box.size
    sdf = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    return float(sdf.min() - g.size[0])


def test_env_finds_the_calves_passing_through_the_hurdle_where_mujoco_c_does_not(env):
    """MuJoCo C's capsule-box test misses a capsule that passes through a thin box
    (benchmarks/contact_check.py: 77 of 1012 penetrating poses, up to 4 cm deep); MJX's
    finds it, and the geometry says MJX is right."""
    p = placed(env, 1.0, 1.50).physics
    ctrl = jnp.asarray(env.index.home_ctrl)
    got = env_touching_pairs(env, p, ctrl)
    missed = got - c_touching_pairs(env, p.qpos, ctrl, p.mocap_pos, p.mocap_quat)
    assert missed == {"FR_calf_obstacle", "FL_calf_obstacle"}
    for calf in ("FR_calf", "FL_calf"):
        assert calf_depth_in_obstacle(env, p.qpos, p.mocap_pos, calf) < -0.01
