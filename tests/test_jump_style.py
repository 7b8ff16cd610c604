"""benchmarks/jump_style.py: the numbers it reads off a running jump's trajectory, checked
on hand-built ones (no policy, no JAX compile)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from bench_scripts import benchmark_script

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


def test_a_trajectory_that_never_reaches_the_hurdle_has_no_clearance(model):
    style = jump_style.episode_style(model, sliding_home_pose(model, 0.5)[:50], 0.3)
    assert style["hind_foot_clearance"] is None
    assert style["hind_calf_clearance"] is None
    assert style["trunk_z_at_guide_knot"] is None


def test_a_missing_run_dir_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", ["jump_style.py", str(tmp_path / "no_run")])
    with pytest.raises(SystemExit) as exit_:
        jump_style.main()
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jump_style.py: ") and "not a run dir" in err
    assert len(err.splitlines()) == 1
