"""Training throughput against the raw physics ceiling of the same scene, in one run.

    python benchmarks/throughput.py [--task locomotion] [--num-envs 8192] [--iterations 20]
                                    [--out benchmarks/results/throughput.json]

(a) raw ceiling: `lax.scan` over a batched `mjx.step` of the task's scene (the
    mjx-testspeed pattern of ../shared/bench/physics_speed.py), physics steps/s;
(b) training: whole PPO iterations (rollout + curriculum + SGD) of `mjx-skills train`'s
    GPU preset at the same env count, env steps/s after the first iteration;
(c) compile_s: time from the first call to the first finished iteration.
ratio = train env steps/s x substeps / raw physics steps/s (target >= 0.5).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import time

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from mjx_skills.config import PRESETS, override
from mjx_skills.env import Env
from mjx_skills.tasks import get_task
from mjx_skills.train import Run


def raw_physics_steps_per_s(env: Env, num_envs: int, nstep: int, unroll: int = 4) -> float:
    """Physics steps/s of a scan over vmap(mjx.step), from the home pose, random ctrl."""
    m, idx = env.mj_model, env.index
    home_q, home_ctrl = jnp.asarray(idx.home_qpos), jnp.asarray(idx.home_ctrl)

    def init(key):
        k1, k2 = jax.random.split(key)
        d = mjx.make_data(env.model)
        ctrl = home_ctrl + 0.3 * jax.random.normal(k1, home_ctrl.shape)
        return d.replace(qpos=home_q, ctrl=ctrl, qvel=0.01 * jax.random.normal(k2, (m.nv,)))

    data = jax.jit(jax.vmap(init))(jax.random.split(jax.random.PRNGKey(0), num_envs))

    @jax.jit
    def run(d):
        def body(d, _):
            return jax.vmap(lambda x: mjx.step(env.model, x))(d), None

        return jax.lax.scan(body, d, None, length=nstep, unroll=unroll)[0]

    jax.block_until_ready(run(data))  # compile + warm up
    t0 = time.perf_counter()
    out = jax.block_until_ready(run(data))
    dt = time.perf_counter() - t0
    assert not bool(jnp.isnan(out.qpos).any()), "raw physics diverged"
    return num_envs * nstep / dt


def train_env_steps_per_s(config, iterations: int) -> tuple[float, float, dict]:
    """(env steps/s after the first iteration, seconds to the first iteration, last metrics)."""
    run = Run.build(config)
    state = run.initial_state()
    jax.block_until_ready(state)
    t0 = time.perf_counter()
    state, metrics = run.iteration(state)
    jax.block_until_ready(metrics)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(iterations):
        state, metrics = run.iteration(state)
        # the CLI fetches metrics every iteration; do the same host sync here
        metrics = jax.device_get(metrics)
    dt = time.perf_counter() - t0
    return iterations * config.ppo.env_steps_per_iteration / dt, compile_s, metrics


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="locomotion")
    p.add_argument("--num-envs", type=int, default=8192)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--raw-steps", type=int, default=400)
    p.add_argument(
        "--out", type=pathlib.Path, default=pathlib.Path("benchmarks/results/throughput.json")
    )
    a = p.parse_args()

    config = override(PRESETS["gpu"], task=a.task, **{"ppo.num_envs": a.num_envs})
    env = Env(get_task(a.task), config.env)  # the same model and options as training
    raw = raw_physics_steps_per_s(env, a.num_envs, a.raw_steps)
    print(f"raw physics: {raw:,.0f} steps/s at {a.num_envs} envs", flush=True)
    sps, compile_s, metrics = train_env_steps_per_s(config, a.iterations)
    substeps = config.env.substeps
    result = {
        "device": str(jax.devices()[0].device_kind),
        "platform": jax.default_backend(),
        "versions": {
            "jax": jax.__version__,
            "mujoco": mujoco.__version__,
            "python": platform.python_version(),
        },
        "task": a.task,
        "num_envs": a.num_envs,
        "unroll_length": config.ppo.unroll_length,
        "num_minibatches": config.ppo.num_minibatches,
        "num_epochs": config.ppo.num_epochs,
        "network": config.ppo.network,
        "substeps": substeps,
        "train_env_steps_per_s": round(sps),
        "train_physics_steps_per_s": round(sps * substeps),
        "raw_physics_steps_per_s": round(raw),
        "ratio": round(sps * substeps / raw, 3),
        "compile_s": round(compile_s, 1),
        "command": f"python benchmarks/throughput.py --task {a.task} --num-envs {a.num_envs} "
        f"--iterations {a.iterations}",
        "date": time.strftime("%Y-%m-%d"),
    }
    print(json.dumps(result, indent=1), flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
