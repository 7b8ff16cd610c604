"""How deep do the feet sink into the floor, and would a stiffer floor contact help?

The running jump's obstacle starts below the floor, yet CPU probes saw it touched while
its top was still 1.4-2.3 cm under the floor (skills_cpu_probes.json): the soft contact
lets a landing foot sink that far. This script drops the robot (home pose, home control,
the running-jump scene, in MuJoCo C and in MJX) from a few heights and with a downward
speed, and records the deepest foot-floor penetration, how still the trunk is over the
last 0.5 s and where it ends, for the scene's foot-floor solref time constant and stiffer ones.
MuJoCo's rule of thumb asks for a time constant of at least two timesteps (2 x 2.5 ms).
CPU, about a minute; writes benchmarks/results/floor_sink.json.

    python benchmarks/floor_sink.py [--time-constants 0.01 0.005]
"""

from __future__ import annotations

import argparse
import json
import pathlib
from functools import partial

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_skills.env import load_model

FEET = ("FR_foot", "FL_foot", "RR_foot", "RL_foot")
DROPS = ((0.0, 0.0), (0.1, 0.0), (0.3, 0.0), (0.0, -3.0))  # (extra height m, z speed m/s)
SECONDS = 2.0


def scene(time_constant: float | None) -> tuple[mujoco.MjModel, float]:
    """The running-jump scene with the foot-floor pairs' solref set to (time_constant, 1),
    or as shipped for None; and the time constant it has."""
    m = load_model("scene_obstacle.xml")
    pairs = [m.pair(f"{foot}_floor").id for foot in FEET]
    if time_constant is not None:
        m.pair_solref[pairs] = (time_constant, 1.0)
    return m, float(m.pair_solref[pairs[0], 0])


def start(m: mujoco.MjModel, height: float, speed: float) -> mujoco.MjData:
    """The home pose and control, raised by `height` (m), vertical speed `speed` (m/s)."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qpos[2] += height
    d.qvel[2] = speed
    return d


def drop(m: mujoco.MjModel, height: float, speed: float) -> dict[str, float]:
    """Deepest foot-floor penetration (mm), the trunk's height range (mm) in the last
    0.5 s and its final height (m: about 0.06 when the robot ends lying down), after a
    drop from the home pose raised by `height` at vertical `speed`."""
    d = start(m, height, speed)
    feet, floor = {m.geom(f).id for f in FEET}, m.geom("floor").id
    deepest, heights = 0.0, []
    for _ in range(int(SECONDS / m.opt.timestep)):
        mujoco.mj_step(m, d)
        for c in d.contact[: d.ncon]:
            if {c.geom1, c.geom2} & feet and floor in (c.geom1, c.geom2):
                deepest = min(deepest, float(c.dist))
        heights.append(float(d.qpos[2]))
    tail = heights[-int(0.5 / m.opt.timestep) :]
    return {
        "deepest_mm": round(-1e3 * deepest, 2),
        "still_range_mm": round(1e3 * float(np.ptp(tail)), 2),
        "trunk_end_m": round(heights[-1], 3),
    }


@partial(jax.jit, static_argnums=(2, 3, 4))
def mjx_rollout(
    mx: mjx.Model, data: mjx.Data, steps: int, floor: int, feet: tuple[int, ...]
) -> tuple[mjx.Data, jax.Array]:
    """`steps` MJX steps and the deepest foot-floor contact distance (m) met on the way.
    The model is an argument, so every time constant and drop shares one compile."""

    def step(data: mjx.Data, _: None) -> tuple[mjx.Data, jax.Array]:
        data = mjx.step(mx, data)
        contact = data._impl.contact
        on_floor = (contact.geom[:, 0] == floor) & jnp.isin(contact.geom[:, 1], jnp.asarray(feet))
        return data, jnp.min(jnp.where(on_floor, contact.dist, 0.0))

    data, dists = jax.lax.scan(step, data, None, steps)
    return data, jnp.min(dists)


def drop_mjx(m: mujoco.MjModel, height: float, speed: float) -> dict[str, float]:
    """The same drop in MJX (impl=jax), which trains the policies: its deepest foot-floor
    penetration (mm) and the trunk's final height (m)."""
    steps, floor = int(SECONDS / m.opt.timestep), m.geom("floor").id
    feet = tuple(m.geom(f).id for f in FEET)
    data = mjx.put_data(m, start(m, height, speed))
    data, deepest = mjx_rollout(mjx.put_model(m), data, steps, floor, feet)
    return {
        "mjx_deepest_mm": round(-1e3 * float(deepest), 2),
        "mjx_trunk_end_m": round(float(data.qpos[2]), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--time-constants",
        type=float,
        nargs="+",
        default=[0.01, 0.005],
        help="stiffer foot-floor solref time constants (s) to try beside the scene's",
    )
    parser.add_argument(
        "--out", default=str(pathlib.Path(__file__).parent / "results" / "floor_sink.json")
    )
    args = parser.parse_args()
    rows = []
    for choice in [None, *args.time_constants]:
        m, tc = scene(choice)
        for height, speed in DROPS:
            row = {
                "time_constant_s": tc,
                "drop_m": height,
                "speed_m_s": speed,
                **drop(m, height, speed),
                **drop_mjx(m, height, speed),
            }
            print(row)
            rows.append(row)
    pathlib.Path(args.out).write_text(
        json.dumps({"scene": "scene_obstacle.xml", "rows": rows}, indent=2) + "\n"
    )


if __name__ == "__main__":
    main()
