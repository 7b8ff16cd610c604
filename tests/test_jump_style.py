"""benchmarks/jump_style.py: the numbers it reads off a running jump's trajectory, checked
on hand-built ones (no policy, no JAX compile)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from bench_scripts import benchmark_script
from helpers import hand_robot

from tasks import running_jump as rj

jump_style = benchmark_script("jump_style")
ASSET = "assets/scene_obstacle.xml"


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(ASSET)


def pitched(deg: float) -> np.ndarray:
    """The quaternion of a trunk pitched `deg` nose up (a rotation about -y)."""
    half = math.radians(-deg) / 2
    return np.array([math.cos(half), 0.0, math.sin(half), 0.0])


@pytest.mark.parametrize("deg", [0.0, 30.0, -45.0])
def test_nose_up_pitch_reads_the_pitch_with_its_sign(deg):
    assert jump_style.nose_up_pitch(pitched(deg)) == pytest.approx(math.radians(deg), abs=1e-9)


def sliding_home_pose(model: mujoco.MjModel, lift: float, deg: float = 0.0) -> np.ndarray:
    """[T, nq]: the home pose lifted by `lift` (m), pitched `deg`, carried from x = 0.5 m
    to 2.5 m in 1 cm steps: over the hurdle (x = 1.6 m) at a known height."""
    home = np.array(model.keyframe("home").qpos)
    qpos = np.repeat(home[None], 201, axis=0)
    qpos[:, 0] = np.linspace(0.5, 2.5, 201)
    qpos[:, 2] += lift
    qpos[:, 3:7] = pitched(deg)
    return qpos


def test_a_level_pose_carried_over_the_hurdle_clears_it_by_its_lift(model):
    # home's feet rest on the floor (sphere bottoms at -0.5 mm), so lifted 0.5 m over a
    # 0.3 m hurdle the hind feet pass 0.2 m over its top, the calves higher
    style = jump_style.episode_style(model, sliding_home_pose(model, 0.5), 0.3)
    assert style["hind_foot_clearance"] == pytest.approx(0.2, abs=0.002)
    assert style["hind_calf_clearance"] > style["hind_foot_clearance"]
    assert style["max_nose_up_deg"] == pytest.approx(0.0, abs=0.1)
    assert style["trunk_z_at_guide_knot"]["trunk_z"] == pytest.approx(0.778, abs=0.002)
    assert not style["trunk_z_at_guide_knot"]["hind_feet_on_floor"]


def test_a_pose_below_the_hurdles_top_reads_negative_and_feet_on_the_floor(model):
    style = jump_style.episode_style(model, sliding_home_pose(model, 0.0), 0.3)
    assert style["hind_foot_clearance"] == pytest.approx(-0.3, abs=0.002)
    assert style["trunk_z_at_guide_knot"]["hind_feet_on_floor"]


def test_a_nose_up_trunk_holds_the_hind_legs_lower(model):
    level = jump_style.episode_style(model, sliding_home_pose(model, 0.5), 0.3)
    rearing = jump_style.episode_style(model, sliding_home_pose(model, 0.5, 40.0), 0.3)
    assert rearing["max_nose_up_deg"] == pytest.approx(40.0, abs=0.1)
    assert rearing["nose_up_deg_at_lowest_hind_point"] == pytest.approx(40.0, abs=0.1)
    # a hind foot sits 0.188 m behind the trunk's centre and 0.256 m below it: pitched
    # 40 deg nose up about that centre it drops 0.188 sin 40 - 0.256 (1 - cos 40) = 0.061 m
    drop = level["hind_foot_clearance"] - rearing["hind_foot_clearance"]
    assert drop == pytest.approx(0.061, abs=0.003)


def test_the_trunk_clears_by_its_lowest_point(model):
    # level and lifted 0.5 m, the box's bottom (0.057 m under its centre) passes 0.5 +
    # home's trunk height - 0.057 - 0.3 over a 0.3 m hurdle; pitched 40 deg nose up its
    # rear bottom corner drops 0.125 sin 40 + 0.057 (cos 40 - 1) lower
    z0 = float(model.keyframe("home").qpos[2])
    level = jump_style.episode_style(model, sliding_home_pose(model, 0.5), 0.3)
    assert level["trunk_clearance"] == pytest.approx(z0 + 0.5 - 0.057 - 0.3, abs=1e-3)
    rearing = jump_style.episode_style(model, sliding_home_pose(model, 0.5, 40.0), 0.3)
    a = math.radians(40.0)
    drop = 0.125 * math.sin(a) + 0.057 * (math.cos(a) - 1.0)
    assert level["trunk_clearance"] - rearing["trunk_clearance"] == pytest.approx(drop, abs=1e-3)
    assert jump_style.episode_style(model, sliding_home_pose(model, 0.0), 0.3)[
        "trunk_clearance"
    ] == pytest.approx(z0 - 0.057 - 0.3, abs=1e-3)  # at rest the box is under the top
    # lying across the hurdle, no corner over it: its bottom edge still is
    across = sliding_home_pose(model, 0.5)
    across[:, 0] = rj.OBSTACLE_X
    style = jump_style.episode_style(model, across, 0.3)
    assert style["trunk_clearance"] == pytest.approx(z0 + 0.5 - 0.057 - 0.3, abs=1e-3)


def test_a_trajectory_that_never_reaches_the_hurdle_has_no_clearance(model):
    style = jump_style.episode_style(model, sliding_home_pose(model, 0.5)[:50], 0.3)
    assert style["hind_foot_clearance"] is None
    assert style["hind_calf_clearance"] is None
    assert style["trunk_clearance"] is None
    assert style["trunk_z_at_guide_knot"] is None


def test_a_level_trunk_on_the_guide_far_from_the_hurdle_costs_nothing(model):
    # the guide is flat at the running height more than 0.9 m before the hurdle: a level
    # trunk there, centre and hind hips, sits on it
    qpos = np.repeat(np.array(model.keyframe("home").qpos)[None], 71, axis=0)
    qpos[:, 0] = np.linspace(0.0, rj.OBSTACLE_X + rj.KNOTS_X[0], 71)  # up to the first knot
    qpos[:, 2] = rj.RUN_HEIGHT
    style = jump_style.episode_style(model, qpos, 0.4)
    assert style["guide_cost"] == pytest.approx({"centre": 0.0, "rear": 0.0}, abs=1e-6)
    assert style["guide_cost_near"] == {"centre": 0.0, "rear": 0.0}  # no step near it


def test_the_rear_cost_of_a_nose_up_trunk_at_the_guides_peak(model):
    height, steps, deg = 0.4, 100, 40.0
    peak = float(rj.guide_height(height, rj.OBSTACLE_X))
    qpos = np.repeat(np.array(model.keyframe("home").qpos)[None], steps, axis=0)
    qpos[:, 0], qpos[:, 2], qpos[:, 3:7] = rj.OBSTACLE_X, peak, pitched(deg)
    # the hind hips, 0.1881 m behind the centre, pitched 40 deg nose up: lower and nearer
    a = math.radians(deg)
    rear_x = rj.OBSTACLE_X - rj.GO1.hip_offset_x * math.cos(a)
    rear_z = peak - rj.GO1.hip_offset_x * math.sin(a)
    dz = rear_z - float(rj.guide_height(height, rear_x))
    style = jump_style.episode_style(model, qpos, height)
    expected = steps * 20 * 0.01 * dz**2  # the same cost at each of its steps
    assert expected > 0.1
    assert style["guide_cost"]["rear"] == pytest.approx(expected, abs=1e-4)
    assert style["guide_cost"]["centre"] == pytest.approx(0.0, abs=1e-4)
    assert style["guide_cost_near"] == style["guide_cost"]  # every step is over the hurdle
    # the rear end read off the hips' bodies is the task's rear_point (pitch > 0 there is
    # nose down)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0]
    mujoco.mj_kinematics(model, data)
    rear = jump_style.rear_end(model, data)
    assert rear == pytest.approx([rear_x, 0.0, rear_z], abs=1e-6)
    robot = hand_robot(x=rj.OBSTACLE_X, z=peak, pitch=-a)
    assert rear == pytest.approx(np.asarray(rj.rear_point(robot)), abs=1e-5)


def test_a_missing_run_dir_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", ["jump_style.py", str(tmp_path / "no_run")])
    with pytest.raises(SystemExit) as exit_:
        jump_style.main()
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jump_style.py: ") and "not a run dir" in err
    assert len(err.splitlines()) == 1
