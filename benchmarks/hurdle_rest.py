"""Can the robot come to rest on the running jump's hurdle, in contact and not terminated?

Both GPU runs that collapsed paid ~40 steps of obstacle contact per episode just before
(skills.json, running jump, collapse.contact_per_step). This script puts the robot in the
home pose on and against the hurdle at the heights where they collapsed (0.274 m and
0.319 m), holds the home control for 1 s in MuJoCo C, and counts the control steps with a
robot-obstacle contact and whether the task's fall termination fires: a state that stays
in contact without ending pays the contact cost every step (unless `touch_ends`, now the
default, ends the episode at the touch). CPU, seconds; writes
benchmarks/results/hurdle_rest.json and, with --frames, hurdle_rest_frames.png.

    python benchmarks/hurdle_rest.py [--frames]
"""

from __future__ import annotations

import argparse
import json
import pathlib

import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_skills.env import load_model
from mjx_skills.robot import GO1, RobotIndex, robot_state
from mjx_skills.task import CONTROL_DT
from mjx_skills.tasks import running_jump as rj

HEIGHTS = (0.274, 0.319)  # m: the obstacle where the two 15-min GPU runs collapsed
# (trunk x offset from the hurdle's centre m, start height above its top m): on it, and
# against its near and far faces
STARTS = ((0.0, 0.06), (0.0, 0.12), (-0.15, 0.06), (0.15, 0.06))
SECONDS = 1.0
RESULTS = pathlib.Path(__file__).parent / "results"


def rest(m: mujoco.MjModel, height: float, dx: float, dz: float) -> tuple[dict, mujoco.MjData]:
    """Hold the home control for SECONDS from the start; the contact and termination tally."""
    d, index = mujoco.MjData(m), RobotIndex.resolve(m)
    mujoco.mj_resetDataKeyframe(m, d, m.keyframe(GO1.home_key).id)
    p = rj.TASK.params(jnp.float32(0.0)).replace(obstacle_height=jnp.float32(height))
    pos, _ = rj.place_obstacle(p)
    d.mocap_pos[0] = np.asarray(pos[0])
    d.qpos[0], d.qpos[2] = rj.OBSTACLE_X + dx, height + dz + GO1.trunk_half_sizes[2]
    obstacle = m.geom("obstacle").id  # it collides only through its pairs with robot geoms
    substeps = round(CONTROL_DT / m.opt.timestep)
    in_contact, ended_at = 0, None
    steps = round(SECONDS / CONTROL_DT)
    for step in range(steps):
        touched = False
        for _ in range(substeps):
            mujoco.mj_step(m, d)
            touched |= any(obstacle in (c.geom1, c.geom2) for c in d.contact[: d.ncon])
        in_contact += touched
        robot = robot_state(
            index, jnp.asarray(d.qpos), jnp.asarray(d.qvel), jnp.asarray(d.actuator_force)
        )
        if ended_at is None and bool(rj.fell(robot)):  # the ending a touch alone leaves on
            ended_at = step
    row = {
        "obstacle_height_m": height,
        "trunk_x_from_hurdle_m": dx,
        "start_trunk_bottom_above_top_m": dz,
        "control_steps": steps,
        "steps_in_contact": in_contact,
        "terminated_at_step": ended_at,
        "final_trunk_pos_m": [round(float(v), 3) for v in d.qpos[:3]],
        "contact_cost": round(in_contact * rj.CONTACT_COST * CONTROL_DT, 2),
    }
    return row, d


def frames(m: mujoco.MjModel, states: list[mujoco.MjData], path: pathlib.Path) -> None:
    """A side view of each start after the hold, a row per height (headless: MUJOCO_GL=egl
    or osmesa)."""
    from PIL import Image

    renderer = mujoco.Renderer(m, 240, 320)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 1.5, 90.0, -10.0
    images = []
    for d in states:
        cam.lookat[:] = [d.qpos[0], 0.0, 0.25]
        renderer.update_scene(d, cam)
        images.append(renderer.render())
    rows = [
        np.concatenate(images[i : i + len(STARTS)], axis=1)
        for i in range(0, len(images), len(STARTS))
    ]
    Image.fromarray(np.concatenate(rows, axis=0)).save(path)  # a row per obstacle height


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", action="store_true", help="also draw hurdle_rest_frames.png")
    p.add_argument("--out", type=pathlib.Path, default=RESULTS / "hurdle_rest.json")
    a = p.parse_args()
    m = load_model("scene_obstacle.xml")
    rows, states = [], []
    for height in HEIGHTS:
        for dx, dz in STARTS:
            row, d = rest(m, height, dx, dz)
            print(json.dumps(row), flush=True)
            rows.append(row)
            states.append(d)
    result = {
        "what": "the robot in the home pose on or against the running jump's hurdle, home "
        f"control held {SECONDS:g} s (MuJoCo C): control steps in contact with it, and "
        "whether the task's fall termination fired",
        "device": "CPU",
        "command": "python benchmarks/hurdle_rest.py" + (" --frames" if a.frames else ""),
        "rows": rows,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1) + "\n")
    if a.frames:
        frames(m, states, a.out.with_name("hurdle_rest_frames.png"))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
