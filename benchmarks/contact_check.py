"""Are the obstacle contacts right? MJX and MuJoCo C against exact geometry.

The running jump's success asks for no robot-obstacle contact, so the contacts MJX
reports decide what the policy is paid for. tests/test_running_jump.py compares the env's
contacts with MuJoCo C's, but C is no ground truth either: this script places each of the
robot's collision shapes that has a pair with the obstacle (the calf capsule, the foot
sphere, the trunk box, sizes read from assets/go1_body.xml) at random poses about the
obstacle's top edge, and asks MJX (impl=jax), MuJoCo C and an exact test whether the
shape penetrates the box, for the obstacle's depths (`--half-depths`, m). The exact test:
a sphere's centre against the box's signed distance; a capsule's segment likewise, its
minimum found by ternary search (the distance is convex along a segment); box against box
by the separating-axis theorem. A pose counts as missed (or false) by an engine when the
exact depth is past 2 mm one way and the engine says the other. CPU, about a minute;
writes benchmarks/results/contact_check.json.

    python benchmarks/contact_check.py [--poses 3000] [--half-depths 0.1 0.05 0.025]
"""

from __future__ import annotations

import argparse
import json
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_skills.env import load_model

TOP = 0.3  # m, the box's top (any height: the box is 1 m tall, the shapes are small)
TOLERANCE = 2e-3  # m: closer calls than this are not counted either way
SHAPES = {"calf": "FR_calf", "foot": "FR_foot", "trunk": "trunk"}  # geoms of the robot

PROBE_XML = """
<mujoco>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="obstacle" mocap="true" pos="0 0 {centre}">
      <geom name="obstacle" type="box" size="{half}" contype="0" conaffinity="0"/>
    </body>
    <body name="probe"><freejoint/>
      <geom name="probe" type="{kind}" size="{size}" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <contact><pair geom1="obstacle" geom2="probe" condim="3"/></contact>
</mujoco>"""


def scene_sizes() -> tuple[dict[str, tuple[str, np.ndarray]], np.ndarray]:
    """From the compiled running-jump scene: each robot shape's MJCF type and size, and
    the obstacle box's half sizes (its depth is what the check varies)."""
    m = load_model("scene_obstacle.xml")
    shapes = {}
    for name, geom in SHAPES.items():
        g = m.geom(geom)
        shapes[name] = (mujoco.mjtGeom(int(g.type[0])).name[7:].lower(), np.asarray(g.size))
    return shapes, np.asarray(m.geom("obstacle").size)


def mjcf(values) -> str:
    """Numbers as an MJCF attribute value."""
    return " ".join(f"{x:g}" for x in values)


def box_sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance from points p (..., 3) to a box at the origin (negative inside)."""
    q = np.abs(p) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(-1), 0.0)


def segment_sdf(a: np.ndarray, b: np.ndarray, half: np.ndarray) -> float:
    """The box's signed distance minimised over the segment a-b (ternary search)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if box_sdf(a + m1 * (b - a), half) < box_sdf(a + m2 * (b - a), half):
            hi = m2
        else:
            lo = m1
    return float(box_sdf(a + lo * (b - a), half))


def box_box_depth(c: np.ndarray, r: np.ndarray, h: np.ndarray, half: np.ndarray) -> float:
    """Separating-axis test of the box (centre c, rotation r, half sizes h) against the
    axis-aligned box at the origin (half sizes `half`): minus the smallest overlap over
    the 15 axes when they overlap (the penetration depth), else the largest gap (a
    lower bound on their distance)."""
    axes = [np.eye(3)[i] for i in range(3)] + [r[:, i] for i in range(3)]
    axes += [np.cross(np.eye(3)[i], r[:, j]) for i in range(3) for j in range(3)]
    gaps = []
    for ax in axes:
        if np.linalg.norm(ax) < 1e-9:
            continue
        ax = ax / np.linalg.norm(ax)
        gaps.append(abs(c @ ax) - np.abs(ax) @ half - np.abs(r.T @ ax) @ h)
    return float(max(gaps))


def exact_depth(kind: str, size: np.ndarray, pos: np.ndarray, rot: np.ndarray, half):
    """Signed penetration of the shape into the box: negative inside (for two boxes,
    positive is a lower bound on the gap; the comparison uses only the sign)."""
    if kind == "sphere":
        return float(box_sdf(pos, half)) - size[0]
    if kind == "capsule":
        axis = rot[:, 2] * size[1]
        return segment_sdf(pos - axis, pos + axis, half) - size[0]
    return box_box_depth(pos, rot, size, half)


def check(kind: str, size: np.ndarray, half: np.ndarray, poses: int, seed: int) -> dict:
    """The three verdicts on `poses` random poses of one shape about the top edge of a
    box with half sizes `half`."""
    centre = np.array([0.0, 0.0, TOP - half[2]])
    xml = PROBE_XML.format(
        centre=f"{centre[2]:g}",
        half=mjcf(half),
        kind=kind,
        size=mjcf(size[:2] if kind == "capsule" else size),
    )
    half_depth = float(half[0])
    m = mujoco.MjModel.from_xml_string(xml)
    rng = np.random.default_rng(seed)
    bound = {"sphere": size[0], "capsule": size[0] + size[1]}.get(kind, np.linalg.norm(size))
    reach = float(bound) + 0.02  # m: from just clear of the box to deep in it
    pos = np.stack(
        [
            rng.uniform(-half_depth - reach, half_depth + reach, poses),
            np.zeros(poses),
            rng.uniform(TOP - reach, TOP + reach, poses),
        ],
        axis=1,
    )
    quat = rng.normal(size=(poses, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)

    d = mujoco.MjData(m)
    c_depth, truth = np.full(poses, np.inf), np.empty(poses)
    for i in range(poses):
        d.qpos[:] = np.r_[pos[i], quat[i]]
        mujoco.mj_forward(m, d)
        if d.ncon:
            c_depth[i] = d.contact.dist[: d.ncon].min()
        rot = d.geom_xmat[1].reshape(3, 3)
        truth[i] = exact_depth(kind, size, pos[i] - centre, rot, half)

    mx = mjx.put_model(m)

    def mjx_depth(qpos: jax.Array) -> jax.Array:
        data = mjx.forward(mx, mjx.make_data(mx).replace(qpos=qpos))
        return jnp.min(data._impl.contact.dist)

    qpos = jnp.asarray(np.concatenate([pos, quat], axis=1), jnp.float32)
    j_depth = np.asarray(jax.jit(jax.vmap(mjx_depth))(qpos))

    inside, outside = truth < -TOLERANCE, truth > TOLERANCE

    def verdict(depth: np.ndarray) -> dict:
        missed = inside & ~(depth < 0)
        return {
            "missed": int(missed.sum()),
            "false": int((outside & (depth < 0)).sum()),
            "deepest_missed_m": round(float(truth[missed].min()), 4) if missed.any() else None,
        }

    return {
        "penetrating": int(inside.sum()),
        "clear": int(outside.sum()),
        "mjx": verdict(j_depth),
        "mujoco_c": verdict(c_depth),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=3000)
    ap.add_argument("--half-depths", type=float, nargs="+", default=[0.1, 0.05, 0.025])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/contact_check.json")
    args = ap.parse_args()
    rows = []
    shapes, obstacle_half = scene_sizes()
    for name, (kind, size) in shapes.items():
        for hd in args.half_depths:
            row = {"shape": name, "geom": SHAPES[name], "type": kind, "half_depth_m": hd}
            half = np.array([hd, *obstacle_half[1:]])
            row |= check(kind, size, half, args.poses, args.seed)
            rows.append(row)
            print(json.dumps(row))
    out = {
        "what": "robot shapes vs the obstacle box at random poses about its top edge: "
        "MJX (impl=jax) and MuJoCo C against exact geometry",
        "mujoco": mujoco.__version__,
        "poses_per_row": args.poses,
        "tolerance_m": TOLERANCE,
        "command": "python benchmarks/contact_check.py",
        "rows": rows,
    }
    pathlib.Path(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
