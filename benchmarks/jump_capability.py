"""How high can our robot get its whole body off the floor? A bound on the running jump.

The running jump asks the robot to pass a 0.40 m obstacle with no part touching it. Before
blaming the reward or the curriculum for a policy that stalls near 0.3 m, ask the
actuators: this script searches open-loop jumps (cross-entropy method over a three-phase
action script: crouch, push, tuck; front and hind legs each with their own hip and knee
actions and phase lengths) from standing, through the env's own actuation (joint-target
reach, low-pass filter, PD actuators, torque limits), and reports the best heights found:

- `trunk`: the trunk's centre;
- `lowest_point`: the robot's lowest point (the lowest of the feet spheres' bottoms, the
  knees and the trunk box's corners), the height a whole body clears at once.
Both count only while the trunk is within 45 deg of level (a robot on its back holds its
feet high). The whole body need not clear at once (a bound over the obstacle can pass the
front legs, then the hind ones), so `lowest_point` is a sufficient height, not a
necessary one; `trunk` is the other side: the trunk centre must pass the obstacle's top by
about the box's half height plus the tucked legs.

A search finds a lower bound on what a policy could do (a closed-loop policy with a run-up
may do better); it says which targets are out of reach of a reach setting, not which are
in. CPU is enough (a few minutes); writes benchmarks/results/jump_capability.json.

    python benchmarks/jump_capability.py [--reach 0.5 0.8 1.0] [--rounds 6] [--population 512]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

os.environ.setdefault("MUJOCO_GL", "egl")  # headless frames (--frames); before mujoco loads

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_skills.env import Env, EnvConfig, butterworth2, filter_rest_state, filter_step
from mjx_skills.robot import GO1, LEGS
from mjx_skills.task import CONTROL_DT
from mjx_skills.tasks import get_task

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
STEPS = 100  # 1 s of control at 100 Hz: a jump is over by then
OBJECTIVES = ("trunk", "lowest_point")
LEVEL = np.cos(np.pi / 4)  # the trunk within 45 deg of level
# the script's parameters, each in [-1, 1]: per leg pair (front, hind) and phase (crouch,
# push, tuck) a hip and a knee action; then each pair's crouch and push lengths
N_ACTIONS = 2 * 3 * 2
N_PARAMS = N_ACTIONS + 4
MAX_PHASE_STEPS = 40


def script_actions(params: jax.Array, joints: tuple[str, ...]) -> jax.Array:
    """[STEPS, 12] actions of one script: crouch, push, tuck, per leg pair."""
    acts = params[:N_ACTIONS].reshape(2, 3, 2)  # pair, phase, (hip, knee)
    lengths = jnp.round((params[N_ACTIONS:].reshape(2, 2) + 1.0) / 2.0 * MAX_PHASE_STEPS)
    t = jnp.arange(STEPS)[:, None]  # [STEPS, 1]
    crouch_end = lengths[:, 0]
    push_end = crouch_end + 1.0 + lengths[:, 1]
    phase = jnp.where(t < crouch_end, 0, jnp.where(t < push_end, 1, 2))  # [STEPS, 2]
    per_pair = jnp.take_along_axis(acts[None], phase[:, :, None, None], axis=2)[:, :, 0]
    out = []
    for name in joints:  # FR_abduction, FR_hip, FR_knee, ...
        leg, _, kind = name.partition("_")
        pair = 0 if leg[0] == "F" else 1
        if kind == "hip":
            out.append(per_pair[:, pair, 0])
        elif kind == "knee":
            out.append(per_pair[:, pair, 1])
        else:
            out.append(jnp.zeros(STEPS))
    return jnp.stack(out, axis=1)


def make_rollout(reach: float):
    """The env, and a jitted function: scripts [n, N_PARAMS] -> (best heights [n, 2] over
    1 s, qpos [n, STEPS, nq], largest |qvel| [n])."""
    env = Env(get_task("backflip"), EnvConfig(action_scale=reach))  # flat floor, calves collide
    m = env.mj_model
    idx = env.index
    model = env.model
    feet = np.asarray(idx.feet)
    foot_r = m.geom_size[feet, 0]
    calf_bodies = np.array(
        [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_calf") for leg in LEGS]
    )
    trunk = idx.trunk_geom
    half = m.geom_size[trunk]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    home = jnp.asarray(idx.home_qpos)
    b, a = butterworth2(env.config.filter_cutoff_hz, 1.0 / CONTROL_DT)  # the env's filter

    def one(params):
        actions = script_actions(params, GO1.joints)
        d = mjx.make_data(model).replace(qpos=home)
        d = mjx.forward(model, d)
        filt = filter_rest_state(b, a, home[idx.qpos_joints])

        def step(carry, action):
            d, filt = carry
            filt, ctrl = filter_step(b, a, filt, env.joint_targets(action))
            d = d.replace(ctrl=ctrl)
            d = jax.lax.fori_loop(0, env.config.substeps, lambda _, x: mjx.step(model, x), d)
            trunk_z = d.geom_xpos[trunk, 2]
            box = d.geom_xpos[trunk] + corners @ d.geom_xmat[trunk].T
            foot_bottom = d.geom_xpos[feet, 2] - foot_r
            knees = d.xpos[calf_bodies, 2]
            lowest = jnp.minimum(
                jnp.min(foot_bottom), jnp.minimum(jnp.min(knees), jnp.min(box[:, 2]))
            )
            level = d.geom_xmat[trunk, 2, 2] > LEVEL
            ok = jnp.all(jnp.isfinite(d.qpos)) & level
            h = jnp.where(ok, jnp.stack([trunk_z, lowest]), -1.0)
            return (d, filt), (h, d.qpos, jnp.max(jnp.abs(d.qvel)))

        _, (heights, qpos, speed) = jax.lax.scan(step, (d, filt), actions)
        return jnp.max(heights, axis=0), qpos, jnp.max(speed)

    return env, jax.jit(jax.vmap(one))


def search(rollout, objective: int, rounds: int, population: int, elite: int, seed: int):
    """Cross-entropy method over scripts in [-1, 1]^N_PARAMS, maximising one height."""
    rng = np.random.default_rng(seed)
    mean, std = np.zeros(N_PARAMS), np.full(N_PARAMS, 0.8)
    best, best_params, history = -np.inf, None, []
    for _ in range(rounds):
        params = np.clip(rng.normal(mean, std, (population, N_PARAMS)), -1.0, 1.0)
        heights = np.asarray(rollout(jnp.asarray(params, jnp.float32))[0])
        score = heights[:, objective]
        top = np.argsort(score)[-elite:]
        mean, std = params[top].mean(0), np.maximum(params[top].std(0), 0.05)
        if score[top[-1]] > best:
            best, best_params = float(score[top[-1]]), params[top[-1]]
        history.append(round(float(score[top[-1]]), 4))
    return best, best_params, history


def save_sheet(env: Env, qpos: np.ndarray, path: pathlib.Path, label: str) -> None:
    """Every 8th state of one script's second, as a 4-column contact sheet (to look at)."""
    from PIL import Image

    from mjx_skills.render import caption, contact_sheet, frames

    images = frames(env.mj_model, qpos, every=8, size=(320, 240))[:12]
    images = [caption(img, f"{label} | {8 * k * env.dt:.2f} s") for k, img in enumerate(images)]
    Image.fromarray(contact_sheet(images)).convert("RGB").quantize(96).save(path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--reach", type=float, nargs="+", default=[0.5, 0.8, 1.0])
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--population", type=int, default=512)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=pathlib.Path, default=RESULTS / "jump_capability.json")
    p.add_argument("--frames", action="store_true", help="a sheet of each best whole-body jump")
    a = p.parse_args()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    for reach in a.reach:
        env, rollout = make_rollout(reach)
        t0 = time.time()
        for k, name in enumerate(OBJECTIVES):
            best, params, history = search(
                rollout, k, a.rounds, a.population, max(8, a.population // 16), a.seed + k
            )
            heights, qpos, speed = jax.device_get(rollout(jnp.asarray(params[None], jnp.float32)))
            row = {
                "reach_rad": reach,
                "objective": name,
                "best_m": round(best, 4),
                "heights_of_that_script_m": dict(
                    zip(OBJECTIVES, np.round(heights[0], 4).tolist(), strict=True)
                ),
                "max_abs_qvel": round(float(speed[0]), 2),  # the env's divergence bound: 100
                "best_per_round_m": history,
                "params": np.round(params, 3).tolist(),
            }
            if name == "lowest_point" and a.frames:
                sheet = a.out.parent / f"jump_capability_reach{reach:g}_frames.png"
                save_sheet(env, qpos[0], sheet, f"reach {reach:g}")
                row["frames"] = sheet.name
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "params"}), flush=True)
        print(f"reach {reach}: {time.time() - t0:.0f} s", flush=True)
    result = {
        "what": __doc__.split("\n\n")[0],
        "device": jax.devices()[0].device_kind,
        "command": "python benchmarks/jump_capability.py "
        + f"--reach {' '.join(f'{r:g}' for r in a.reach)} --rounds {a.rounds} "
        + f"--population {a.population} --seed {a.seed}"
        + " --frames" * a.frames,
        "home_trunk_height_m": 0.278,
        "rows": rows,
    }
    a.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
