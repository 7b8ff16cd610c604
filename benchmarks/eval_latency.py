"""The training loop's periodic evaluation: two calls (the current mu, then mu = 1) against
one call that steps both groups in one batch, on this device, in one process.

    python benchmarks/eval_latency.py [--task barrel_roll] [--eval-envs 256] [--reps 5]
                                      [--out benchmarks/results/eval_latency.json]

A few hundred envs leave a GPU latency-bound: each control step costs about the same at
256 envs as at 512, so one batched scan should take about half of two. On the H100, the
barrel roll's evaluations (two scans of 200 steps at 256 envs, every 25 iterations) were
~0.93 s each, ~36 s of a 4.5-minute run (metrics.jsonl wall-time gaps of skills.json's run).
"""

from __future__ import annotations

import argparse
import pathlib
import time

import jax
import jax.numpy as jnp
from throughput import write_result  # benchmarks/ is this script's sys.path[0]

from mjx_skills.config import PRESETS, override
from mjx_skills.train import Run

RESULTS = pathlib.Path(__file__).parent / "results"


def seconds_per_call(fn, reps: int) -> tuple[float, float]:
    """(first call incl. compile, median of `reps` timed calls after it), in s."""
    t = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return first, sorted(times)[len(times) // 2]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="barrel_roll")
    p.add_argument("--eval-envs", type=int, default=256)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--out", type=pathlib.Path, default=RESULTS / "eval_latency.json")
    a = p.parse_args()
    preset = "gpu" if jax.default_backend() == "gpu" else "cpu"
    config = override(PRESETS[preset], task=a.task, eval_envs=a.eval_envs)
    run = Run.build(config)
    state = run.initial_state()
    evaluate = run.evaluate  # built for config.eval_envs envs per mu
    key = jax.random.PRNGKey(0)

    def two_calls():
        return [evaluate(state.params, state.normalizer, jnp.float32(mu), key) for mu in (0.5, 1.0)]

    def one_call():
        return evaluate(state.params, state.normalizer, jnp.asarray([0.5, 1.0]), key)

    first_two, two = seconds_per_call(two_calls, a.reps)
    first_one, one = seconds_per_call(one_call, a.reps)
    result = {
        "device": jax.devices()[0].device_kind,
        "task": a.task,
        "eval_envs_per_mu": a.eval_envs,
        "episode_length": run.env.task.episode_length,
        "two_calls_s": round(two, 4),
        "one_batched_call_s": round(one, 4),
        "ratio_one_over_two": round(one / two, 3),
        "first_call_s": {"two_calls": round(first_two, 2), "one_batched_call": round(first_one, 2)},
        "reps": a.reps,
        "command": f"python benchmarks/eval_latency.py --task {a.task} --eval-envs {a.eval_envs}",
    }
    write_result(a.out, result)


if __name__ == "__main__":
    main()
