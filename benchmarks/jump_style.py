"""How does a running-jump policy pass the hurdle? Numbers for what its frames show.

Two runs' policies can rear alike before the hurdle and still differ in what decides a
clearance: whether the trunk has pitched over by the time the hind legs cross, which lifts
them, or is still nose up, which holds them low (jump_style_running_jump.json, NOTES.md).
The guiding trajectory sees the trunk's height only, so both can follow it. This script
rolls out a run's policy (its mode) at a given mu on the CPU and reports, per episode:

- `max_nose_up_deg`: the trunk's largest nose-up pitch before its centre passes the hurdle;
- `trunk_z_at_guide_knot`: where the trunk's centre passes the guide's knot 0.45 m before
  the hurdle, its height (`trunk_z`), the guide's (`guide_z`) and whether a hind foot was
  on the floor (`hind_feet_on_floor`);
- `hind_foot_clearance`, `hind_calf_clearance`: the lowest point of a hind foot (sphere) or
  calf (capsule) above the hurdle's top while that part is over the hurdle (negative: it
  went into it; near 0: it grazed it);
- `trunk_clearance`: the lowest point of the trunk's box above the hurdle's top while that
  point is over the hurdle (what catches it once the hind legs are lifted);
  clearances are read at the control steps (100 Hz) and contacts at the physics steps
  (400 Hz), so a few mm here can be a touch in between;
- `nose_up_deg_at_lowest_hind_point`: the trunk's pitch at that lowest point's step (a
  trunk still nose up there holds the hind legs low);
- `guide_cost` (`guide_cost_near`: within 0.6 m of the hurdle): the guide term's cost at
  its default weight (20) for the trunk's centre and its rear end, the hind hips (the task's
  `rear_trajectory_deviation_l2`): the centre's cannot tell a trunk still nose up over the
  hurdle from one pitched over; the rear's can;
- `success`, `touched_by_hind_legs`: the task's own detectors.

    python benchmarks/jump_style.py RUN_DIR [--best] [--mu 0.9 1.0] [--episodes 8]
                                    [--out benchmarks/results/jump_style.json]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import mujoco
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_skills import checkpoint  # noqa: E402
from mjx_skills.evaluate import load_run  # noqa: E402
from mjx_skills.render import episode_qpos, rollout  # noqa: E402
from mjx_skills.robot import HIND_LEGS  # noqa: E402
from mjx_skills.task import CONTROL_DT  # noqa: E402
from mjx_skills.train import RunDirError  # noqa: E402
from tasks import running_jump as rj  # noqa: E402

ON_FLOOR = 0.005  # m: a foot sphere's bottom this close to the floor counts as on it
AXIS_SAMPLES = np.linspace(-1.0, 1.0, 11)  # points along a calf capsule's axis
EDGE_SAMPLES = 26  # points along each long edge of the trunk's box (1 cm apart)
NEAR = 0.6  # m: guide_cost_near counts steps with the trunk's centre this close to the hurdle
REAR_HIPS = ("RR_hip", "RL_hip")  # bodies: the trunk's rear end is their midpoint


def nose_up_pitch(quat: np.ndarray) -> float:
    """Pitch (rad, positive nose up) of a trunk quaternion (w, x, y, z): the angle of its
    forward axis above the horizontal."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    forward = rot.reshape(3, 3)[:, 0]
    return float(np.arctan2(forward[2], np.hypot(forward[0], forward[1])))


def geom_points(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """[k, 3] points on a geom's axis (a sphere's centre; along a capsule's z axis), each
    to be taken with the geom's radius."""
    centre = data.geom_xpos[geom]
    if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_CAPSULE:
        return centre[None]
    axis = data.geom_xmat[geom].reshape(3, 3)[:, 2] * model.geom_size[geom][1]
    return centre + AXIS_SAMPLES[:, None] * axis


def box_edge_points(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """[4 * k, 3] world points along a box geom's four edges parallel to its x axis (the
    trunk's long edges, corners included): the trunk is five times as long as the hurdle is
    deep, so it can lie across it with no corner over it."""
    half = model.geom_size[geom]
    along = np.linspace(-1.0, 1.0, EDGE_SAMPLES)
    local = np.array(
        [[x * half[0], y * half[1], z * half[2]] for y in (-1, 1) for z in (-1, 1) for x in along]
    )
    return data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T


def lowest_over(points: np.ndarray, radius: float, height: float) -> float | None:
    """The lowest of `points` ([k, 3], each taken with `radius`) above a hurdle of `height`,
    among those over it; None where none is."""
    front_face = rj.OBSTACLE_X - rj.OBSTACLE_HALF_SIZE[0]
    back_face = rj.OBSTACLE_X + rj.OBSTACLE_HALF_SIZE[0]
    over = (points[:, 0] >= front_face - radius) & (points[:, 0] <= back_face + radius)
    return float(points[over, 2].min()) - radius - height if over.any() else None


def rear_end(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """[3] world position of the trunk's rear end, the midpoint of the hind hips (after
    mj_kinematics): the point rj.rear_point computes from the trunk's pose."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in REAR_HIPS]
    return data.xpos[ids].mean(axis=0)


def guide_cost(height: float, centre: np.ndarray, rear: np.ndarray, near: np.ndarray) -> dict:
    """{"centre", "rear"}: the guide term's cost at the task's default weight
    (rj.GUIDE_WEIGHT), summed over the steps where `near` ([T] bool) holds, of the trunk's
    centre and rear end ([T, 3] each), each against the guide at its own forward position."""
    cost = {}
    for name, pos in (("centre", centre), ("rear", rear)):
        guide = np.asarray(rj.guide_height(height, pos[:, 0]), np.float64)
        dev = np.square(pos[:, 2] - guide)
        cost[name] = round(float(rj.GUIDE_WEIGHT * CONTROL_DT * dev[near].sum()), 4)
    return cost


def episode_style(model: mujoco.MjModel, qpos: np.ndarray, height: float) -> dict:
    """The style numbers of one episode's qpos trajectory over a hurdle of `height`."""
    data = mujoco.MjData(model)
    geom = {
        (leg, part): mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_{part}")
        for leg in HIND_LEGS
        for part in ("foot", "calf")
    }
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, rj.GO1.trunk_geom)
    knot_x = rj.OBSTACLE_X + rj.KNOTS_X[1]
    max_pitch, at_knot = -np.inf, None
    clearance = {"foot": np.inf, "calf": np.inf}
    trunk_clearance = np.inf
    pitch_at_lowest = None  # the trunk's pitch when a hind part was lowest over the hurdle
    rear = np.zeros((len(qpos), 3))  # the trunk's rear end at each step
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        rear[t] = rear_end(model, data)
        trunk_x, trunk_z = float(q[0]), float(q[2])
        if trunk_x < rj.OBSTACLE_X:
            max_pitch = max(max_pitch, nose_up_pitch(q[3:7]))
        if at_knot is None and trunk_x >= knot_x:
            foot_bottoms = [
                data.geom_xpos[geom[leg, "foot"]][2] - model.geom_size[geom[leg, "foot"]][0]
                for leg in HIND_LEGS
            ]
            at_knot = {
                "trunk_z": round(trunk_z, 3),
                "guide_z": round(float(rj.guide_height(height, trunk_x)), 3),
                "hind_feet_on_floor": bool(min(foot_bottoms) < ON_FLOOR),
            }
        trunk_lowest = lowest_over(box_edge_points(model, data, trunk), 0.0, height)
        if trunk_lowest is not None:
            trunk_clearance = min(trunk_clearance, trunk_lowest)
        for (_, part), g in geom.items():
            lowest = lowest_over(geom_points(model, data, g), model.geom_size[g][0], height)
            if lowest is not None:
                if lowest < min(clearance.values()):
                    pitch_at_lowest = nose_up_pitch(q[3:7])
                clearance[part] = min(clearance[part], lowest)
    centre = np.asarray(qpos, np.float64)[:, :3]
    near = np.abs(centre[:, 0] - rj.OBSTACLE_X) <= NEAR
    return {
        "max_nose_up_deg": round(float(np.degrees(max_pitch)), 1),
        "trunk_z_at_guide_knot": at_knot,
        "hind_foot_clearance": None if np.isinf(clearance["foot"]) else round(clearance["foot"], 3),
        "nose_up_deg_at_lowest_hind_point": None
        if pitch_at_lowest is None
        else round(float(np.degrees(pitch_at_lowest)), 1),
        "hind_calf_clearance": None if np.isinf(clearance["calf"]) else round(clearance["calf"], 3),
        "trunk_clearance": None if np.isinf(trunk_clearance) else round(trunk_clearance, 3),
        "guide_cost": guide_cost(height, centre, rear, np.ones(len(centre), bool)),
        "guide_cost_near": guide_cost(height, centre, rear, near),
    }


def median(values: list[float], digits: int = 4) -> float | None:
    """The median, rounded (the values are rounded already: this keeps float noise out of
    the printed line); None for no values."""
    return round(float(np.median(values)), digits) if values else None


def measure(run_dir: pathlib.Path, best: bool, mu: float, episodes: int) -> dict:
    run, state, step = load_run(run_dir, best)
    if run.env.task.name != "running_jump":
        raise ValueError(f"{run_dir}: a {run.env.task.name} run, not a running jump")
    qpos, outs = rollout(run, state, mu, episodes)
    done = np.asarray(outs.done)
    height = float(run.env.task.curriculum.value(mu))
    rows = []
    for e, q in enumerate(episode_qpos(qpos, done)):
        row = episode_style(run.env.mj_model, q, height)
        last = len(q) - 1  # the step its episode ended at (episode_qpos cut it there)
        row["success"] = bool(np.asarray(outs.success)[last, e])
        touched = np.asarray(outs.episode_stats["touched_by_hind_legs"])
        row["touched_by_hind_legs"] = bool(touched[last, e] > 0.5)
        rows.append(row)
    pitches = [r["max_nose_up_deg"] for r in rows]
    clear = [r["hind_foot_clearance"] for r in rows if r["hind_foot_clearance"] is not None]
    calf = [r["hind_calf_clearance"] for r in rows if r["hind_calf_clearance"] is not None]
    trunk = [r["trunk_clearance"] for r in rows if r["trunk_clearance"] is not None]
    return {
        "run": str(run_dir),
        "checkpoint": int(step),
        "best": best,
        "mu": mu,
        "obstacle_height_m": round(height, 3),
        "episodes": rows,
        "median_max_nose_up_deg": median(pitches, 2),
        "median_hind_foot_clearance_m": median(clear),
        "median_hind_calf_clearance_m": median(calf),
        "median_trunk_clearance_m": median(trunk),
        **{
            f"median_guide_cost_{k}": median([r["guide_cost"][k] for r in rows])
            for k in ("centre", "rear")
        },
        "success_rate": float(np.mean([r["success"] for r in rows])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--best", action="store_true", help="the run's best/ checkpoint")
    parser.add_argument("--mu", type=float, nargs="+", default=[1.0])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--out", type=pathlib.Path, help="write the results here (JSON)")
    args = parser.parse_args()
    if args.episodes < 1 or any(not 0.0 <= m <= 1.0 for m in args.mu):
        parser.error("--episodes must be >= 1 and each --mu in [0, 1]")
    try:
        results = [measure(args.run_dir, args.best, m, args.episodes) for m in args.mu]
    except (checkpoint.CheckpointError, RunDirError, OSError, ValueError) as e:
        print(f"jump_style.py: {str(e).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2) from None
    for r in results:
        print(
            f"mu {r['mu']:.2f} ({r['obstacle_height_m']} m): success {r['success_rate']:.2f}, "
            f"nose up {r['median_max_nose_up_deg']} deg, hind-foot clearance "
            f"{r['median_hind_foot_clearance_m']} m, hind-calf clearance "
            f"{r['median_hind_calf_clearance_m']} m, trunk clearance "
            f"{r['median_trunk_clearance_m']} m, guide cost centre "
            f"{r['median_guide_cost_centre']} rear {r['median_guide_cost_rear']} "
            f"(medians of {len(r['episodes'])})"
        )
    if args.out:
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
