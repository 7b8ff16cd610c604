"""Data-parallel scaling on one host: training env steps/s on 1, 2, 4, 8 local GPUs at a
fixed number of envs per GPU, and the wall time for a task to reach mu = 1 on one GPU and
on all of them. Writes benchmarks/results/multigpu.json.

    python benchmarks/multigpu.py [--envs-per-gpu 8192] [--task locomotion]
                                  [--mu-task backflip --mu-minutes 10]

Each GPU count runs in its own process of this script (compile time and memory are that
count's alone); the same code path as `mjx-skills train --devices N`.
scaling_efficiency = steps/s on N / (N x steps/s on 1) (target >= 0.85 at the largest N).
On a CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N gives N devices to try it.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile
import time

import jax
from throughput import (  # benchmarks/ is this script's sys.path[0]
    run_child,
    train_env_steps_per_s,
    write_result,
)

from mjx_skills import logs
from mjx_skills.config import PRESETS, override
from mjx_skills.curricula import threshold
from mjx_skills.train import train


def gpu_counts(available: int) -> list[int]:
    """1, 2, 4, 8, ... up to the local device count (and that count itself)."""
    counts = [n for n in (1, 2, 4, 8, 16) if n <= available]
    return counts if available in counts else [*counts, available]


def measure_row(task: str, n: int, envs_per_gpu: int, iterations: int, preset: str) -> dict:
    """Training throughput on the first n local devices."""
    config = override(PRESETS[preset], task=task, **{"ppo.num_envs": n * envs_per_gpu})
    sps, compile_s, _ = train_env_steps_per_s(config, iterations, jax.local_devices()[:n])
    return {
        "gpus": n,
        "envs_per_gpu": envs_per_gpu,
        "num_envs": n * envs_per_gpu,
        "env_steps_per_s": round(sps),
        "compile_s": round(compile_s, 1),
    }


def with_efficiency(rows: list[dict]) -> list[dict]:
    """Each row's scaling efficiency against the one-GPU row."""
    one = next(r["env_steps_per_s"] for r in rows if r["gpus"] == 1)
    return [
        r | {"scaling_efficiency": round(r["env_steps_per_s"] / (r["gpus"] * one), 3)} for r in rows
    ]


class ReachedMu1(Exception):
    """Raised from the reporter to end a timing run at mu = 1 (its run dir is temporary)."""


def minutes_to_mu_1(task: str, n: int, minutes: float, envs_per_gpu: int, preset: str) -> dict:
    """Train `task` on n devices (envs_per_gpu each) until mu = 1 or the time budget."""
    config = override(
        PRESETS[preset],
        task=task,
        max_minutes=minutes,
        total_steps=10**12,
        eval_every=0,
        **{"ppo.num_envs": n * envs_per_gpu},
    )
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = pathlib.Path(tmp) / task
        reached: list[float] = []

        def stop_at_mu_1(row: dict) -> None:
            if row["mu"] >= 1.0 - threshold.ON_TOP and not reached:
                reached.append(row["wall_s"])
                raise ReachedMu1

        try:
            train(config, run_dir, devices=jax.local_devices()[:n], reporter=stop_at_mu_1)
        except ReachedMu1:
            pass
        rows = logs.read_metrics(run_dir)
    return {
        "task": task,
        "gpus": n,
        "num_envs": n * envs_per_gpu,
        "minutes_to_mu_1": round(reached[0] / 60.0, 2) if reached else None,
        "minutes_budget": minutes,
        "final_mu": round(rows[-1]["mu"], 4) if rows else None,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="locomotion")
    p.add_argument("--envs-per-gpu", type=int, default=8192)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--preset", default="gpu", choices=sorted(PRESETS))
    p.add_argument("--mu-task", help="also time this task to mu = 1 on one GPU and on all")
    p.add_argument("--mu-minutes", type=float, default=10.0)
    p.add_argument("--gpus", type=int, help=argparse.SUPPRESS)  # one row, in a child
    p.add_argument("--to-mu", action="store_true", help=argparse.SUPPRESS)
    p.add_argument(
        "--out", type=pathlib.Path, default=pathlib.Path("benchmarks/results/multigpu.json")
    )
    a = p.parse_args()
    if a.gpus and a.to_mu:
        print(
            json.dumps(minutes_to_mu_1(a.mu_task, a.gpus, a.mu_minutes, a.envs_per_gpu, a.preset))
        )
        return
    if a.gpus:
        print(json.dumps(measure_row(a.task, a.gpus, a.envs_per_gpu, a.iterations, a.preset)))
        return

    common = ["--envs-per-gpu", str(a.envs_per_gpu), "--preset", a.preset]
    rows = []
    for n in gpu_counts(jax.local_device_count()):
        rows.append(
            run_child(
                __file__,
                [*common, "--task", a.task, "--gpus", str(n), "--iterations", str(a.iterations)],
            )
        )
        print(json.dumps(rows[-1]), flush=True)
    good = [r for r in rows if "error" not in r]
    result = {
        "device": str(jax.devices()[0].device_kind),
        "local_devices": jax.local_device_count(),
        "task": a.task,
        "rows": with_efficiency(good) if any(r["gpus"] == 1 for r in good) else rows,
        "failed": [r for r in rows if "error" in r],
        "command": f"python benchmarks/multigpu.py --task {a.task} --envs-per-gpu {a.envs_per_gpu}"
        + ("" if a.preset == "gpu" else f" --preset {a.preset}"),
        "date": time.strftime("%Y-%m-%d"),
    }
    if a.mu_task:
        counts = sorted({1, jax.local_device_count()})
        mu_args = [*common, "--to-mu", "--mu-task", a.mu_task, "--mu-minutes", str(a.mu_minutes)]
        result["time_to_mu_1"] = [run_child(__file__, [*mu_args, "--gpus", str(n)]) for n in counts]
        result["command"] += f" --mu-task {a.mu_task} --mu-minutes {a.mu_minutes:g}"
    write_result(a.out, result)


if __name__ == "__main__":
    main()
