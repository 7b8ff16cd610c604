"""Where a PPO iteration's time goes, phase by phase, on this device.

    python benchmarks/breakdown.py [--tasks locomotion,running_jump] [--sizes 8192,32768]
        [--impl jax] [--set ppo.unroll_length=40 ...] [--repeats 10] [--trace DIR]
        [--out FILE.json]

For each task and size, each phase is its own jitted function on the batch `mjx-skills
train` builds (the GPU preset at that size, with any --set fields), from the state three
iterations in, timed as the median of --repeats calls after a compiling one. The three
rollout phases step the same trajectories: env replays the policy's actions (recorded
once), and physics each of env's steps from the state env stepped it from (so an episode
that ends and restarts costs the same in both):
    physics    the action filter, the task's assist wrench (wall backflip) and
               `env.physics_step` (the substeps of `mjx.step` and the task's contact
               flags) alone;
    env        `env.step_batch`: physics plus the task's observation, reward, termination,
               memory and resets;
    rollout    `ppo.rollout`: env plus policy inference and sampling;
    sgd        the epochs x minibatches of updates on that rollout's data;
    iteration  the whole jitted iteration (rollout, normaliser, curriculum, sgd, metrics);
    loop       the iteration plus the host fetch of its metrics, as train.py runs it.
The differences name the overheads beyond physics (issue 6): env - physics is the task
code, rollout - env the policy, iteration - rollout - sgd the rest inside the iteration
(normaliser, curriculum, metric reductions), loop - iteration the host round trip.
`raw_physics_steps_per_s` is throughput.py's ceiling of the same scene and size (batched
`mjx.step` from the home pose), for reference: a different trajectory, so not a phase.
--trace DIR also writes a jax.profiler trace of three iterations of each configuration
(TensorBoard's profile plugin or Perfetto read it).
--sgd-gae-unrolls 1,20 times the sgd phase alone instead, once per `ppo.gae_unroll`, on
one rollout's data, the unrolls' calls taking turns: an A/B of GAE's loop that costs one
rollout compile and one sgd compile per unroll.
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
from skills import add_set_argument  # benchmarks/, this script's folder
from throughput import batch_fields, comma_names, comma_sizes, raw_physics_steps_per_s

from mjx_skills import ppo
from mjx_skills.config import PRESETS, override
from mjx_skills.env import ENV_AXIS, IMPLS
from mjx_skills.train import Run


def median_ms(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median wall milliseconds of each call to a finished result, after one warm-up call
    each (the compile). The calls take turns within each repeat, so a change in the
    machine's load falls on every phase alike."""
    for call in calls.values():
        jax.block_until_ready(call())
    times = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            t0 = time.perf_counter()
            jax.block_until_ready(call())
            times[name].append(time.perf_counter() - t0)
    return {name: 1e3 * statistics.median(t) for name, t in times.items()}


def phase_functions(run: Run) -> dict[str, Callable]:
    """The jitted phases of `run`'s iteration, each from a training state."""
    env, cfg = run.env, run.config.ppo
    make_policy = ppo_networks.make_inference_fn(run.networks)
    loss_fn = ppo.make_loss_fn(run.networks, cfg)

    def mu_of(ts: ppo.TrainState) -> jax.Array:
        return ppo.per_env(ts.curriculum.mu, cfg.num_envs)

    @jax.jit
    def physics_phase(trajectory):
        """The physics of each recorded step, from the state the env stepped from."""
        control = jax.vmap(env.control)
        # named as step_batch names it: warp's contact flags read a world's index from it
        physics_step = functools.partial(env.physics_step, nworld=cfg.num_envs)
        step = jax.vmap(physics_step, axis_name=ENV_AXIS)

        wrench = jax.vmap(lambda mu, contacts: env.assist_wrench(env.task.params(mu), contacts))

        def one(_, step_input):
            physics, filt, action, mu, contacts = step_input
            _, ctrl = control(filt, action)
            return None, step(physics, ctrl, wrench(mu, contacts))

        return jax.lax.scan(one, None, trajectory)[1]

    def env_scan(ts: ppo.TrainState, actions: jax.Array, record: bool):
        mu = mu_of(ts)

        def body(state, action):
            before = (state.physics, state.filter, action, state.mu, state.contacts)
            state, out = env.step_batch(state, action, mu)
            return state, before if record else out

        return jax.lax.scan(body, ts.env_state, actions)[1]

    env_phase = jax.jit(functools.partial(env_scan, record=False))
    # each step's physics state, filter, action, mu and contacts: what physics replays
    record = jax.jit(functools.partial(env_scan, record=True))

    @jax.jit
    def rollout_phase(ts: ppo.TrainState, key: jax.Array):
        policy = make_policy((ts.normalizer, ts.params.policy))
        return ppo.rollout(env, policy, ts.env_state, mu_of(ts), key, cfg.unroll_length)

    def sgd(ts: ppo.TrainState, data, key: jax.Array):
        return ppo.update(loss_fn, run.optimizer, cfg, ts, ts.normalizer, data, key)

    # one device's mesh, as the iteration's: sgd reduces its gradients over the mesh axis
    sgd_phase = jax.jit(
        jax.shard_map(sgd, mesh=run.mesh, in_specs=P(), out_specs=P(), check_vma=False)
    )
    return {
        "record": record,
        "physics": physics_phase,
        "env": env_phase,
        "rollout": rollout_phase,
        "sgd": sgd_phase,
    }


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
    actions = data.action  # [T, B, nu]: the policy's, replayed by env
    trajectory = phases["record"](state, actions)  # and the states physics steps from
    # the iteration donates its state: it runs on its own copy, threaded through
    holder = {"state": jax.tree.map(jnp.copy, state)}

    def iterate(fetch: bool):
        holder["state"], m = run.iteration(holder["state"])
        return jax.device_get(m) if fetch else m

    calls = {  # the first four read `state` itself, which no iteration donates
        "physics": lambda: phases["physics"](trajectory),
        "env": lambda: phases["env"](state, actions),
        "rollout": lambda: phases["rollout"](state, key),
        "sgd": lambda: phases["sgd"](state, data, key),
        "iteration": lambda: iterate(False),
        "loop": lambda: iterate(True),
    }
    ms = median_ms(calls, repeats)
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
        **batch_fields(run.config),
        "gae_unroll": cfg.gae_unroll,
        "substeps": substeps,
        "repeats": repeats,
        "warm_s": round(warm_s, 1),
        "ms_per_iteration": {k: round(v, 2) for k, v in ms.items()},
        "share_of_loop": {k: round(v / loop, 3) for k, v in overheads.items()},
        "train_env_steps_per_s": round(cfg.num_envs * cfg.unroll_length / (loop / 1e3)),
        "physics_phase_steps_per_s": round(physics_steps / (ms["physics"] / 1e3)),
        "raw_physics_steps_per_s": round(raw),
    }


def sgd_by_gae_unroll(config, unrolls: list[int], repeats: int) -> dict:
    """Milliseconds of the sgd phase at each GAE unroll, on the same rollout's data."""
    runs = {
        u: Run.build(override(config, **{"ppo.gae_unroll": u}), jax.local_devices()[:1])
        for u in unrolls
    }
    first = runs[unrolls[0]]
    state = first.initial_state()
    key = jax.random.PRNGKey(1)
    _, data, _ = phase_functions(first)["rollout"](state, key)
    sgd = {u: phase_functions(run)["sgd"] for u, run in runs.items()}
    ms = median_ms(
        {f"gae_unroll={u}": functools.partial(sgd[u], state, data, key) for u in unrolls}, repeats
    )
    return {
        **batch_fields(first.config),
        "repeats": repeats,
        "sgd_ms": {k: round(v, 2) for k, v in ms.items()},
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="locomotion", help="comma-separated task names")
    p.add_argument("--sizes", default="8192", help="comma-separated env counts")
    p.add_argument("--impl", default="jax", choices=IMPLS)
    add_set_argument(p, "a config field, e.g. ppo.unroll_length=40 (repeatable)")
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--trace", type=pathlib.Path, help="write jax.profiler traces under here")
    p.add_argument("--out", type=pathlib.Path, help="JSON file (default: stdout only)")
    p.add_argument(
        "--sgd-gae-unrolls", help="time only the sgd phase at these gae_unrolls, e.g. 1,20"
    )
    a = p.parse_args()
    try:
        sizes = comma_sizes(a.sizes)
    except ValueError:
        p.error(f"--sizes must be comma-separated integers, got {a.sizes!r}")
    if not sizes or min(sizes) < 1 or a.repeats < 1:
        p.error("--sizes and --repeats must be >= 1")
    try:
        unrolls = comma_sizes(a.sgd_gae_unrolls) if a.sgd_gae_unrolls else []
    except ValueError:
        p.error(f"--sgd-gae-unrolls must be comma-separated integers, got {a.sgd_gae_unrolls!r}")
    if unrolls and not all(1 <= u <= 10_000 for u in unrolls):
        p.error("--sgd-gae-unrolls must be in 1..10000")
    configs = []
    for task in comma_names(a.tasks):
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
        rows.append(
            sgd_by_gae_unroll(c, unrolls, a.repeats) if unrolls else measure(c, a.repeats, trace)
        )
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
