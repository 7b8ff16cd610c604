"""Wall backflip on the CPU: the wall's angle and the assistive force follow mu (the force
is zero off the wall and at mu = 1), reward-term signs, the success detector on synthetic
trajectories, and in the env: contacts with a tilted wall as MuJoCo C finds them, and the
assistive push turning the trunk backwards.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from helpers import c_touching_pairs, env_touching_pairs, hand_robot

from mjx_skills.env import Env, EnvConfig
from mjx_skills.robot import RobotState
from mjx_skills.tasks import TASKS, wall_backflip

WB = wall_backflip
DT = 0.01
N = len(WB.WALL_PAIRS) + len(WB.FLOOR_PAIRS)
FEET = (1, 2, 3, 4)


def robot(**kw) -> RobotState:
    return hand_robot(n_contacts=N, **kw)


def parts(r, memory=None, mu=0.0):
    p = WB.params(jnp.float32(mu))
    m = WB.init_memory() if memory is None else memory
    _, terms = WB.reward(r, jnp.zeros(12), jnp.zeros(12), p, m)
    return {k: float(v) for k, v in terms.items()}


# --- curriculum: wall angle and help ---------------------------------------------------


@pytest.mark.parametrize(
    "mu, angle, help_",
    [(0.0, 45.0, 1.0), (0.25, 67.5, 1.0), (0.5, 90.0, 1.0), (0.75, 90.0, 0.5), (1.0, 90.0, 0.0)],
)
def test_wall_angle_and_help_follow_mu(mu, angle, help_):
    p = WB.params(jnp.float32(mu))
    assert math.degrees(float(p.wall_angle)) == pytest.approx(angle, abs=1e-4)
    assert float(p.assist) == pytest.approx(help_, abs=1e-6)
    assert float(WB.TASK.curriculum.value(jnp.float32(mu))) == pytest.approx(angle, abs=1e-4)
    also = WB.TASK.curriculum.also["assist_force_N"](jnp.float32(mu))
    assert float(also) == pytest.approx(help_ * WB.ASSIST_LIFT, abs=1e-4)


@pytest.mark.parametrize(
    "mu, penalty, angle, help_",
    [(0.0, 0.0, 45.0, 1.0), (0.1, 5.0, 45.0, 1.0), (0.2, 10.0, 45.0, 1.0), (0.6, 10.0, 90.0, 1.0)]
    + [(0.8, 10.0, 90.0, 0.5), (1.0, 10.0, 90.0, 0.0)],
)
def test_a_penalty_ramp_comes_before_the_wall_rises(mu, penalty, angle, help_):
    """With penalty_ramp 0.2 the penalty grows to its full 10 over mu 0-0.2 at the 45-deg
    wall with full help; the wall and the help then follow the rest of mu as without it."""
    task = WB.make(penalty_ramp=0.2, termination_penalty=10.0)
    p = task.params(jnp.float32(mu))
    assert float(p.termination_penalty) == pytest.approx(penalty, abs=1e-5)
    assert math.degrees(float(p.wall_angle)) == pytest.approx(angle, abs=1e-4)
    assert float(p.assist) == pytest.approx(help_, abs=1e-6)
    assert float(task.curriculum.value(jnp.float32(mu))) == pytest.approx(angle, abs=1e-4)
    logged = task.curriculum.also["termination_penalty"](jnp.float32(mu))
    assert float(logged) == pytest.approx(penalty, abs=1e-5)


def test_without_a_ramp_the_penalty_is_fixed_and_bad_options_are_refused():
    for mu in (0.0, 0.5, 1.0):
        assert float(WB.params(jnp.float32(mu)).termination_penalty) == WB.TERMINATION_PENALTY
    with pytest.raises(ValueError, match="penalty_ramp"):
        WB.make(penalty_ramp=0.7)
    with pytest.raises(ValueError, match="termination_penalty"):
        WB.make(termination_penalty=-1.0)


@pytest.mark.parametrize("mu", [0.0, 0.2, 0.5, 1.0])
def test_the_walls_face_meets_the_floor_at_its_angle(mu):
    p = WB.params(jnp.float32(mu))
    pos, quat = (np.asarray(a[0], np.float64) for a in WB.place_wall(p))
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    half = np.asarray(WB.WALL_HALF_SIZE)
    # the bottom edge of the face towards the robot (local -x face, -z end)
    corner = pos + rot @ np.array([-half[0], 0.0, -half[2]])
    np.testing.assert_allclose(corner, [WB.WALL_BASE_X, 0.0, 0.0], atol=1e-5)
    up_the_face = rot[:, 2]  # the slab's long axis
    angle = math.degrees(math.atan2(up_the_face[2], up_the_face[0]))
    assert angle == pytest.approx(math.degrees(float(p.wall_angle)), abs=1e-3)


def test_help_only_on_the_wall_and_none_at_mu_1():
    on, off = np.zeros(N), np.zeros(N)
    on[list(FEET)] = 1.0
    full = WB.assist(WB.params(jnp.float32(0.0)), jnp.asarray(on))
    np.testing.assert_allclose(full, [0, 0, WB.ASSIST_LIFT, 0, -WB.ASSIST_PITCH_TORQUE, 0])
    assert not np.any(np.asarray(WB.assist(WB.params(jnp.float32(0.0)), jnp.asarray(off))))
    assert not np.any(np.asarray(WB.assist(WB.params(jnp.float32(1.0)), jnp.asarray(on))))
    trunk_only = np.zeros(N)
    trunk_only[0] = 1.0  # the trunk on the wall is no push-off
    assert not np.any(np.asarray(WB.assist(WB.params(jnp.float32(0.0)), jnp.asarray(trunk_only))))


def test_a_gain_scales_the_help_which_still_fades_to_none_at_mu_1():
    on = np.zeros(N)
    on[list(FEET)] = 1.0
    task = WB.make(assist_gain=2.0)
    at = {mu: WB.assist(task.params(jnp.float32(mu)), jnp.asarray(on)) for mu in (0.0, 0.75, 1.0)}
    np.testing.assert_allclose(at[0.0], [0, 0, 240.0, 0, -80.0, 0])
    np.testing.assert_allclose(at[0.75], [0, 0, 120.0, 0, -40.0, 0], atol=1e-4)
    assert not np.any(np.asarray(at[1.0]))
    assert task.curriculum.also["assist_force_N"](0.0) == pytest.approx(240.0)
    with pytest.raises(ValueError, match="assist_gain"):
        WB.make(assist_gain=0.0)


def test_the_episode_length_option_is_in_seconds_and_checked():
    assert WB.make().episode_length == 250
    assert WB.make(episode_seconds=3.5).episode_length == 350
    for bad in (1.0, 11.0, float("nan")):
        with pytest.raises(ValueError, match="episode_seconds"):
            WB.make(episode_seconds=bad)


def test_registered():
    s = TASKS["wall_backflip"].summary()
    assert s["curriculum"] == "environment-driven: wall angle 45 -> 90 deg"
    assert s["scene"] == "scene_wall.xml"
    # what --curriculum-metric may judge: the return, the success and each episode stat
    assert s["curriculum_metrics"] == [
        "return",
        "success",
        "airborne_rotation",
        "landed_flip",
        "max_rotation",
        "touched_wall",
    ]


# --- reward terms ----------------------------------------------------------------------

TOUCHED = WB.init_memory().replace(touched_wall=jnp.asarray(True))
TURNED = TOUCHED.replace(max_rotation=jnp.float32(WB.FULL_TURN + 0.1))  # the full turn done


def test_running_at_the_wall_pays_until_the_feet_touch_it():
    assert parts(robot(vx=2.0))["run_at_wall"] == pytest.approx(2.0 * DT)
    assert parts(robot(vx=9.0))["run_at_wall"] == pytest.approx(WB.MAX_SPEED * DT)
    assert parts(robot(vx=2.0), TOUCHED)["run_at_wall"] == 0.0


def test_backward_pitch_pays_only_after_the_wall():
    back = robot(pitch_rate=-8.0)
    assert parts(back)["pitch_rate"] == 0.0  # a flip on the floor is not a wall flip
    assert parts(back, TOUCHED)["pitch_rate"] == pytest.approx(8.0 * DT)
    assert parts(robot(pitch_rate=8.0), TOUCHED)["pitch_rate"] == 0.0  # forwards
    done = TOUCHED.replace(rotation=jnp.float32(WB.FULL_TURN + 0.1))
    done = done.replace(max_rotation=done.rotation)
    assert parts(back, done)["pitch_rate"] == 0.0
    settled = done.replace(rotation=jnp.float32(WB.FULL_TURN - 0.1))  # landed, pitched back
    assert parts(back, settled)["pitch_rate"] == 0.0  # the turn was done: no second one


def test_landing_upright_pays_after_the_turn():
    done = TOUCHED.replace(rotation=jnp.float32(WB.FULL_TURN + 0.1))
    done = done.replace(max_rotation=done.rotation)
    assert parts(robot(), done)["landing_upright"] == pytest.approx(2.0 * DT)
    settled = done.replace(rotation=jnp.float32(WB.FULL_TURN - 0.1))  # landed, pitched back
    assert parts(robot(), settled)["landing_upright"] == pytest.approx(2.0 * DT)
    assert parts(robot(), TOUCHED)["landing_upright"] == 0.0
    assert parts(robot(pitch=2.5), done)["landing_upright"] == pytest.approx(0.0, abs=1e-7)


def test_turning_on_past_the_full_turn_costs_what_the_option_asks():
    """`overturn_cost` charges each rad of backward pitch after the full turn (the spin a
    landing must stop), clipped like the pitch rate's reward; pitching forwards to level
    out is free, and the turn itself is not charged. Off by default."""
    task = WB.make(overturn_cost=1.5)
    p = task.params(jnp.float32(0.5))

    def cost(r, m) -> float:
        return float(task.reward(r, jnp.zeros(12), jnp.zeros(12), p, m)[1]["overturn_rate"])

    assert cost(robot(pitch_rate=-4.0), TURNED) == pytest.approx(-1.5 * 4.0 * DT)
    assert cost(robot(pitch_rate=-99.0), TURNED) == pytest.approx(-1.5 * WB.MAX_PITCH_RATE * DT)
    assert cost(robot(pitch_rate=4.0), TURNED) == 0.0  # levelling out forwards
    assert cost(robot(pitch_rate=-4.0), TOUCHED) == 0.0  # still turning
    assert "overturn_rate" not in parts(robot(pitch_rate=-4.0), TURNED)  # default: no cost
    for bad in (-1.0, 11.0, float("nan")):
        with pytest.raises(ValueError, match="overturn_cost"):
            WB.make(overturn_cost=bad)


def test_the_landing_weight_option_scales_landing_upright_alone():
    task = WB.make(landing_weight=6.0)
    p = task.params(jnp.float32(0.5))
    got = task.reward(robot(), jnp.zeros(12), jnp.zeros(12), p, TURNED)[1]
    assert float(got["landing_upright"]) == pytest.approx(6.0 * DT)
    assert float(got["joint_torque_l2"]) == pytest.approx(parts(robot(), TURNED)["joint_torque_l2"])
    with pytest.raises(ValueError, match="landing_weight"):
        WB.make(landing_weight=-1.0)


# --- success on synthetic trajectories ---------------------------------------------------


FLOOR = tuple(range(len(WB.WALL_PAIRS), N))  # feet and calves on the floor


def flip(
    turn=1.02 * WB.FULL_TURN,
    touch=True,
    land_on_back=False,
    hold=60,
    tumble=False,
    settle=0.0,
    rear=0.0,
):
    """Run up, rear `rear` rad backwards on the floor over 10 steps, touch the wall, turn
    `turn` backwards in 60 steps (in the air, or with a calf on the floor if `tumble`),
    pitch `settle` rad forwards on the feet over 10 steps (a landing that levels an
    overshoot out), then stand."""
    states = [robot(x=0.02 * i, vx=2.0) for i in range(60)]
    states += [
        robot(x=1.2, pitch=-rear * (i + 1) / 10, pitch_rate=-rear / (10 * DT), contacts=FLOOR)
        for i in range(10 if rear else 0)
    ]
    states.append(robot(x=1.3, vx=0.5, pitch=-rear, contacts=FEET if touch else ()))
    rate = turn / (60 * DT)
    for i in range(60):
        grounded = FLOOR[-1:] if tumble else ()
        pitch = -rear - rate * DT * (i + 1)
        states.append(robot(x=1.3, z=0.5, pitch=pitch, pitch_rate=-rate, contacts=grounded))
    states += [
        robot(x=1.0, z=0.28, pitch=settle * (i + 1) / 10, pitch_rate=settle / (10 * DT))
        for i in range(10 if settle else 0)
    ]
    end_pitch = math.pi if land_on_back else 0.0
    states += [robot(x=1.0, z=0.28 if not land_on_back else 0.12, pitch=end_pitch)] * hold
    return states


def play(states, mu=1.0, terminated_at_end=False):
    p = WB.params(jnp.float32(mu))
    m = WB.init_memory()
    for r in states:
        m = WB.update_memory(m, r, p)
    return bool(WB.success(m, states[-1], p, jnp.asarray(terminated_at_end))), m


def test_a_landed_unaided_wall_flip_counts():
    ok, m = play(flip())
    assert ok and float(m.max_rotation) == pytest.approx(1.02 * WB.FULL_TURN, rel=1e-3)


def test_a_wall_flip_that_overshoots_and_settles_back_level_counts():
    ok, m = play(flip(turn=WB.FULL_TURN + 0.3, settle=0.38))
    assert float(m.rotation) == pytest.approx(WB.FULL_TURN - 0.08, abs=1e-3)
    assert ok


def test_a_flip_begun_by_rearing_up_before_the_wall_counts():
    """The turn is the trunk's since the episode's start (it starts level), not since the
    wall: sampled at mu 0.84, a CPU-trained policy reared up ~25 deg on average before its
    feet touched the wall, and many of its episodes ended upright after a flip whose turn
    since the touch was ~5.9 rad, short of 2 pi: no landing paid, none counted."""
    rear = math.radians(30.0)
    ok, m = play(flip(turn=WB.FULL_TURN - rear + 0.05, rear=rear))
    assert ok and float(m.max_rotation) == pytest.approx(WB.FULL_TURN + 0.05, abs=1e-3)
    assert parts(robot(z=0.28), m)["landing_upright"] > 0.0  # the landing pays
    # rearing alone pays no rotation: the pitch rate pays only once the feet touched the wall
    m, paid = WB.init_memory(), 0.0
    for r in flip(rear=rear, touch=False)[:71]:  # the run-up and the rearing
        paid += parts(r, m)["pitch_rate"]
        m = WB.update_memory(m, r, WB.params(jnp.float32(1.0)))
    assert paid == 0.0 and float(m.rotation) == pytest.approx(rear, abs=1e-3)


def test_what_does_not_count():
    assert not play(flip(), mu=0.9)[0]  # the wall still helped
    assert not play(flip(turn=math.pi))[0]  # half a flip
    assert not play(flip(touch=False))[0]  # a flip without the wall
    assert not play(flip(land_on_back=True))[0]
    assert not play(flip(hold=40))[0]  # 0.4 s on the feet
    assert not play(flip(), terminated_at_end=True)[0]
    ok, m = play(flip(tumble=True))  # the turn made over a leg on the floor
    assert not ok and float(m.airborne_rotation) == 0.0


def test_a_landed_flip_is_logged_with_the_walls_help_too():
    """Success needs mu = 1 (no help); the episode's `landed_flip` shows the flips landed
    before that, and leaves out what does not count for any help."""

    def landed(states) -> float:
        return float(WB.TASK.episode_stats(play(states, mu=0.0)[1])["landed_flip"])

    assert landed(flip()) == 1.0 and not play(flip(), mu=0.0)[0]
    for bad in (flip(turn=math.pi), flip(touch=False), flip(hold=40), flip(tumble=True)):
        assert landed(bad) == 0.0


# --- the env ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def env():
    return Env(WB.TASK, EnvConfig(init_joint_noise=0.0, init_vel_noise=0.0))


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


def test_contacts_with_the_ramp_match_mujoco_c(env):
    state = jax.jit(env.reset)(jax.random.PRNGKey(0), jnp.float32(0.0))  # a 45 deg ramp
    qpos = state.physics.qpos.at[0].set(1.35)  # the front feet are in the ramp
    physics = state.physics.replace(qpos=qpos)
    ctrl = jnp.asarray(env.index.home_ctrl)
    got = env_touching_pairs(env, physics, ctrl)
    assert got == c_touching_pairs(env, qpos, ctrl, physics.mocap_pos, physics.mocap_quat)
    assert {"FR_foot_wall", "FL_foot_wall"} <= got and "RR_foot_wall" not in got


def test_the_walls_help_turns_the_trunk_backwards(env, step):
    """The same state, once with the feet on the wall in the last step: the help lifts
    the trunk and pitches it backwards; at mu = 1 there is no help."""
    state = jax.jit(env.reset)(jax.random.PRNGKey(0), jnp.float32(0.0))
    on = np.zeros(N, np.float32)
    on[list(FEET)] = 1.0
    action = jnp.zeros(12)

    def after(contacts, mu):
        s = state.replace(contacts=jnp.asarray(contacts), mu=jnp.float32(mu))
        new, _ = step(s, action, jnp.float32(mu))
        return np.asarray(new.physics.qvel)

    off, helped, unaided = after(np.zeros(N), 0.0), after(on, 0.0), after(on, 1.0)
    assert helped[4] - off[4] < -0.3  # backward pitch rate (trunk y), rad/s: 20 N m for 10 ms
    assert helped[2] - off[2] > 0.02  # lifted
    np.testing.assert_allclose(unaided, off, atol=1e-5)
