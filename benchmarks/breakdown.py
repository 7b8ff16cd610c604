"""Where a PPO iteration's time goes, phase by phase, on this device.

    python benchmarks/breakdown.py [--tasks locomotion,running_jump] [--sizes 8192,32768]
        [--impl jax] [--set ppo.unroll_length=40 ...] [--repeats 10] [--trace DIR]
        [--out FILE.json]

For each task and size, each phase is its own jitted function on the batch `mjx-skills
train` builds (the GPU preset at that size, with any --set fields), timed as the median of
--repeats calls after a compiling one:
    physics    unroll x substeps steps of the batched `mjx.step` alone (throughput.py's
               raw ceiling, from the home pose);
    env        unroll control steps of `env.step_batch` at fixed actions: physics plus the
               task's observation, reward, termination, resets and action filter;
    rollout    `ppo.rollout`: env plus policy inference and sampling;
    sgd        the epochs x minibatches of updates on one rollout's data;
    iteration  the whole jitted iteration (rollout, normaliser, curriculum, sgd, metrics);
    loop       the iteration plus the host fetch of its metrics, as train.py runs it.
The differences name the overheads beyond physics (issue 6): env - physics is the task
code, rollout - env the policy, iteration - rollout - sgd the rest inside the iteration
(normaliser, curriculum, metric reductions), loop - iteration the host round trip.
--trace DIR also writes a jax.profiler trace of three iterations of each configuration
(TensorBoard's profile plugin or Perfetto read it).
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import pathlib
import shlex
import statistics
import sys
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
from brax.training.agents.ppo import networks as ppo_networks
from jax.sharding import PartitionSpec as P
from skills import parse_setting  # benchmarks/, this script's folder
from throughput import raw_physics_steps_per_s

from mjx_skills import ppo
from mjx_skills.config import PRESETS, override
from mjx_skills.train import Run


def median_ms(call: Callable[[], object], repeats: int) -> float:
    """Median wall milliseconds of `call()` to a finished result, after one warm-up call
    (the compile)."""
    jax.block_until_ready(call())
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(call())
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def phase_functions(run: Run) -> dict[str, Callable]:
    """The jitted env, rollout and sgd phases of `run`'s iteration, each from a state."""
    env, cfg = run.env, run.config.ppo
    make_policy = ppo_networks.make_inference_fn(run.networks)
    loss_fn = ppo.make_loss_fn(run.networks, cfg)

    def mu_of(ts: ppo.TrainState) -> jax.Array:
        return ppo.per_env(ts.curriculum.mu, cfg.num_envs)

    @jax.jit
    def env_phase(ts: ppo.TrainState):
        action = jnp.zeros((cfg.num_envs, env.action_size))
        mu = mu_of(ts)

        def body(state, _):
            return env.step_batch(state, action, mu)

        return jax.lax.scan(body, ts.env_state, None, length=cfg.unroll_length)

    @jax.jit
    def rollout_phase(ts: ppo.TrainState, key: jax.Array):
        policy = make_policy((ts.normalizer, ts.params.policy))
        return ppo.rollout(env, policy, ts.env_state, mu_of(ts), key, cfg.unroll_length)

    def sgd(ts: ppo.TrainState, data, key: jax.Array):
        data = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), data)  # batch-major, as training
        loss = functools.partial(loss_fn, entropy_cost=ppo.entropy_cost_at(cfg, ts.curriculum.mu))
        return ppo.sgd(loss, run.optimizer, ts.params, ts.opt_state, ts.normalizer, data, key, cfg)

    # one device's mesh, as the iteration's: sgd reduces its gradients over the mesh axis
    sgd_phase = jax.jit(
        jax.shard_map(sgd, mesh=run.mesh, in_specs=P(), out_specs=P(), check_vma=False)
    )
    return {"env": env_phase, "rollout": rollout_phase, "sgd": sgd_phase}


def measure(config, repeats: int, trace: pathlib.Path | None) -> dict:
    """Milliseconds per iteration of each phase, and their shares of the loop's."""
    run = Run.build(config, jax.local_devices()[:1])
    cfg, substeps = run.config.ppo, run.config.env.substeps
    state = run.initial_state()
    t0 = time.perf_counter()
    for _ in range(3):  # past the first resets, into the episodes' steady mix
        state, metrics = run.iteration(state)
    jax.block_until_ready(metrics)
    warm_s = time.perf_counter() - t0

    physics_steps = cfg.num_envs * cfg.unroll_length * substeps
    raw = raw_physics_steps_per_s(run.env, cfg.num_envs, cfg.unroll_length * substeps)
    phases = phase_functions(run)
    key = jax.random.PRNGKey(1)
    _, data, _ = phases["rollout"](state, key)
    ms = {
        "physics": 1e3 * physics_steps / raw,
        "env": median_ms(lambda: phases["env"](state), repeats),
        "rollout": median_ms(lambda: phases["rollout"](state, key), repeats),
        "sgd": median_ms(lambda: phases["sgd"](state, data, key), repeats),
    }

    holder = {"state": state}  # the iteration donates its state: thread it through

    def iterate(fetch: bool):
        holder["state"], m = run.iteration(holder["state"])
        return jax.device_get(m) if fetch else m

    ms["iteration"] = median_ms(lambda: iterate(False), repeats)
    ms["loop"] = median_ms(lambda: iterate(True), repeats)
    if trace is not None:
        with jax.profiler.trace(str(trace)):
            for _ in range(3):
                iterate(True)

    loop = ms["loop"]
    overheads = {
        "physics": ms["physics"],
        "task_code": ms["env"] - ms["physics"],
        "policy": ms["rollout"] - ms["env"],
        "sgd": ms["sgd"],
        "rest_of_iteration": ms["iteration"] - ms["rollout"] - ms["sgd"],
        "host": ms["loop"] - ms["iteration"],
    }
    return {
        "task": config.task,
        "impl": run.config.env.impl,
        "num_envs": cfg.num_envs,
        "unroll_length": cfg.unroll_length,
        "num_minibatches": cfg.num_minibatches,
        "num_epochs": cfg.num_epochs,
        "network": cfg.network,
        "substeps": substeps,
        "repeats": repeats,
        "warm_s": round(warm_s, 1),
        "ms_per_iteration": {k: round(v, 2) for k, v in ms.items()},
        "share_of_loop": {k: round(v / loop, 3) for k, v in overheads.items()},
        "train_env_steps_per_s": round(cfg.num_envs * cfg.unroll_length / (loop / 1e3)),
        "raw_physics_steps_per_s": round(raw),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="locomotion", help="comma-separated task names")
    p.add_argument("--sizes", default="8192", help="comma-separated env counts")
    p.add_argument("--impl", default="jax", choices=("jax", "warp"))
    p.add_argument(
        "--set",
        type=parse_setting,
        action="append",
        default=[],
        dest="settings",
        metavar="NAME=VALUE",
        help="a config field, e.g. ppo.unroll_length=40",
    )
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--trace", type=pathlib.Path, help="write jax.profiler traces under here")
    p.add_argument("--out", type=pathlib.Path, help="JSON file (default: stdout only)")
    a = p.parse_args()
    try:
        sizes = [int(n) for n in a.sizes.split(",")]
    except ValueError:
        p.error(f"--sizes must be comma-separated integers, got {a.sizes!r}")
    if min(sizes) < 1 or a.repeats < 1:
        p.error("--sizes and --repeats must be >= 1")
    configs = []
    for task in a.tasks.split(","):
        for n in sizes:
            try:
                config = override(
                    PRESETS["gpu"],
                    task=task,
                    **{"ppo.num_envs": n, "env.impl": a.impl} | dict(a.settings),
                )
                config.validate(1)
            except (ValueError, KeyError) as e:
                p.error(f"{task} at {n} envs: {e}")
            configs.append(config)
    device = jax.devices()[0]
    rows = []
    for c in configs:
        trace = a.trace and a.trace / f"{c.task}_{c.ppo.num_envs}"
        rows.append(measure(c, a.repeats, trace))
        print(json.dumps(rows[-1]), flush=True)
    result = {
        "device": device.device_kind,
        "platform": device.platform,
        "rows": rows,
        "command": "python benchmarks/breakdown.py " + shlex.join(sys.argv[1:]),
        "date": datetime.date.today().isoformat(),
    }
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
