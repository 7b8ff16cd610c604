"""Training throughput against the raw physics ceiling of the same scene, in one run.

    python benchmarks/throughput.py [--task locomotion] [--num-envs 8192] [--iterations 20]
                                    [--out benchmarks/results/throughput.json]
    python benchmarks/throughput.py --grid --tasks locomotion,running_jump,backflip \
        --sizes 4096,8192,16384,32768 [--impls jax,warp] \
        [--raw-tasks double_jump,wall_backflip --raw-sizes 4096,8192,16384,32768]

The grid measures every (task, size, impl) in its own process (so compile time and peak
memory are that configuration's alone) and adds the results as `rows` beside the
headline fields of the first task at --num-envs. --raw-tasks x --raw-sizes add the raw
ceiling alone (no training) for the sizes a task's training rows do not cover, one process
per (task, impl): the scenes whose contact load differs (platforms, wall) at every size,
without a training measurement for each. With `--tasks=` (none) the grid is raw rows alone, and
the file has no training headline (merge_throughput.py takes it as a grid).

(a) raw ceiling: `lax.scan` over a batched `mjx.step` of the task's scene (the
    mjx-testspeed pattern of ../shared/bench/physics_speed.py), physics steps/s;
(b) training: whole PPO iterations (rollout + curriculum + SGD) of `mjx-skills train`'s
    GPU preset at the same env count, env steps/s after the first iteration;
(c) compile_s: time from the first call to the first finished iteration;
(d) peak_mem_bytes_per_env: the device's peak memory in use over the process (GPU), per env.
ratio = train env steps/s x substeps / raw physics steps/s (target >= 0.5).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import pathlib
import platform
import subprocess
import sys
import time
from collections.abc import Callable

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

    template = env.data_template(num_envs)  # impl="warp" sizes its contacts by the batch

    def init(key):
        k1, k2 = jax.random.split(key)
        d = template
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


def train_env_steps_per_s(config, iterations: int, devices=None) -> tuple[float, float, dict]:
    """(env steps/s after the first iteration, seconds to the first iteration, last metrics)."""
    run = Run.build(config, devices)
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


def batch_fields(config) -> dict:
    """What a result row says of the config it measured: task, impl and the PPO batch
    (breakdown.py's rows too)."""
    cfg = config.ppo
    return {
        "task": config.task,
        "impl": config.env.impl,
        "num_envs": cfg.num_envs,
        "unroll_length": cfg.unroll_length,
        "num_minibatches": cfg.num_minibatches,
        "num_epochs": cfg.num_epochs,
        "network": cfg.network,
    }


def peak_memory_bytes() -> int | None:
    """The device's peak bytes in use so far (None where the backend does not say)."""
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


def measure(task: str, num_envs: int, iterations: int, raw_steps: int, impl: str) -> dict:
    """One configuration: raw ceiling, training throughput, compile time, peak memory."""
    config = override(PRESETS["gpu"], task=task, **{"ppo.num_envs": num_envs, "env.impl": impl})
    env = Env(get_task(task), config.env)  # the same model and options as training
    raw = raw_physics_steps_per_s(env, num_envs, raw_steps)
    print(f"{task} {impl} {num_envs}: raw physics {raw:,.0f} steps/s", flush=True)
    sps, compile_s, _ = train_env_steps_per_s(config, iterations)
    substeps = config.env.substeps
    peak = peak_memory_bytes()
    fields = {"task": task, "scene": env.task.scene} | batch_fields(config)
    return fields | {
        "gae_unroll": config.ppo.gae_unroll,
        "substeps": substeps,
        "train_env_steps_per_s": round(sps),
        "train_physics_steps_per_s": round(sps * substeps),
        "raw_physics_steps_per_s": round(raw),
        "ratio": round(sps * substeps / raw, 3),
        "compile_s": round(compile_s, 1),
        "peak_mem_bytes_per_env": None if peak is None else round(peak / num_envs),
        "constraint_rows_per_world": env.rows_per_world,
    }


def measure_raw(task: str, sizes: list[int], raw_steps: int, impl: str) -> list[dict]:
    """The raw ceiling alone of a task's scene at each size (one process, one model)."""
    config = override(PRESETS["gpu"], task=task, **{"env.impl": impl})
    env = Env(get_task(task), config.env)
    rows = []
    for n in sizes:
        row = {"task": task, "scene": env.task.scene, "impl": impl, "num_envs": n}
        row["constraint_rows_per_world"] = env.rows_per_world
        try:
            raw = raw_physics_steps_per_s(env, n, raw_steps)
        except Exception as e:  # e.g. out of memory at the largest size: keep the others
            rows.append(row | {"error": str(e).splitlines()[0][:200]})
            continue
        print(f"{task} {impl} {n}: raw physics {raw:,.0f} steps/s", file=sys.stderr, flush=True)
        rows.append(row | {"raw_physics_steps_per_s": round(raw)})
    return rows


def run_child(script: str, args: list[str]) -> dict:
    """`script` with `args` in a fresh process (its own compile and peak memory): its last
    stdout line, parsed; a failure (e.g. out of memory) as {"args", "error"}."""
    done = subprocess.run([sys.executable, script, *args], capture_output=True, text=True)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["?"])[-1][:200]
        return {"args": args, "error": tail}
    return json.loads(done.stdout.strip().splitlines()[-1])


def write_result(out: pathlib.Path, result: dict) -> None:
    print(json.dumps(result, indent=1), flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")


def warp_version() -> str | None:
    """warp-lang's version where it is installed (impl=warp rows need it)."""
    try:
        return importlib.metadata.version("warp-lang")
    except importlib.metadata.PackageNotFoundError:
        return None


def comma_names(text: str) -> list[str]:
    """A comma-separated flag's items ("" is none); breakdown.py parses its flags with it too."""
    return [x for x in text.split(",") if x]


def comma_sizes(text: str) -> list[int]:
    return [int(x) for x in comma_names(text)]


def grid_rows(a: argparse.Namespace, save: Callable[[list[dict]], None]) -> list[dict]:
    """Each (task, size, impl) in a fresh process of this script, then the raw-only
    ceilings of --raw-tasks at the --raw-sizes no training row measured; `save` gets the
    rows so far after each (a grid cut short, e.g. by a device's time limit, keeps them)."""
    rows = []
    tasks, impls, trained = comma_names(a.tasks), comma_names(a.impls), comma_sizes(a.sizes)
    for task in tasks:
        for impl in impls:
            for n in trained:
                args = ["--row", "--task", task, "--num-envs", str(n), "--impl", impl]
                args += ["--iterations", str(a.iterations), "--raw-steps", str(a.raw_steps)]
                row = run_child(__file__, args)
                if "error" in row:  # e.g. out of memory at the largest size: say so
                    row = {"task": task, "impl": impl, "num_envs": n, "error": row["error"]}
                rows.append(row)
                print(json.dumps(rows[-1]), flush=True)
                save(rows)
    for task in comma_names(a.raw_tasks):
        sizes = [n for n in comma_sizes(a.raw_sizes) if task not in tasks or n not in trained]
        for impl in impls if sizes else []:
            args = ["--raw-row", "--task", task, "--impl", impl, "--raw-steps", str(a.raw_steps)]
            out = run_child(__file__, args + ["--raw-sizes", ",".join(map(str, sizes))])
            if isinstance(out, dict):  # the child failed: one error row for its sizes
                failed = {"task": task, "impl": impl, "error": out["error"]}
                out = [failed | {"num_envs": n} for n in sizes]
            rows += out
            print(json.dumps(out), flush=True)
            save(rows)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="locomotion")
    p.add_argument("--num-envs", type=int, default=8192)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--raw-steps", type=int, default=400)
    p.add_argument("--impl", default="jax")
    p.add_argument("--grid", action="store_true", help="also measure --tasks x --sizes x --impls")
    p.add_argument("--tasks", default="locomotion,running_jump,backflip")
    p.add_argument("--sizes", default="4096,8192,16384,32768")
    p.add_argument("--impls", default="jax")
    p.add_argument("--raw-tasks", default="", help="tasks whose raw ceiling alone is measured")
    p.add_argument("--raw-sizes", default="4096,8192,16384,32768")
    p.add_argument("--row", action="store_true", help=argparse.SUPPRESS)  # one grid cell
    p.add_argument("--raw-row", action="store_true", help=argparse.SUPPRESS)  # raw-only cells
    p.add_argument(
        "--out", type=pathlib.Path, default=pathlib.Path("benchmarks/results/throughput.json")
    )
    a = p.parse_args()
    if a.row:
        print(json.dumps(measure(a.task, a.num_envs, a.iterations, a.raw_steps, a.impl)))
        return
    if a.raw_row:
        print(json.dumps(measure_raw(a.task, comma_sizes(a.raw_sizes), a.raw_steps, a.impl)))
        return

    command = (
        f"python benchmarks/throughput.py --task {a.task} --num-envs {a.num_envs} "
        f"--iterations {a.iterations} --impl {a.impl}"
    )
    if a.grid:
        command += f" --grid --tasks {a.tasks} --sizes {a.sizes} --impls {a.impls}"
        if a.raw_tasks:
            command += f" --raw-tasks {a.raw_tasks} --raw-sizes {a.raw_sizes}"
    header = {
        "device": str(jax.devices()[0].device_kind),
        "platform": jax.default_backend(),
        "versions": {
            "jax": jax.__version__,
            "mujoco": mujoco.__version__,
            "python": platform.python_version(),
            "warp": warp_version(),
        },
    }
    dated = {"command": command, "date": time.strftime("%Y-%m-%d")}

    def save_partial(rows: list[dict]) -> None:  # the final write drops `partial`
        a.out.parent.mkdir(parents=True, exist_ok=True)
        partial = header | dated | {"partial": True, "rows": rows}
        a.out.write_text(json.dumps(partial, indent=1) + "\n")

    rows = grid_rows(a, save_partial) if a.grid else []
    if a.grid and not comma_names(a.tasks):  # raw ceilings alone: no training to head them
        write_result(a.out, header | dated | {"rows": rows})
        return
    # the headline: the grid's row for --task/--num-envs/--impl where it has one
    same = [
        r for r in rows if (r["task"], r["num_envs"], r["impl"]) == (a.task, a.num_envs, a.impl)
    ]
    head = same[0] if same and "error" not in same[0] else None
    head = head or measure(a.task, a.num_envs, a.iterations, a.raw_steps, a.impl)
    result = header | head | dated
    if a.grid:
        result["rows"] = rows
    write_result(a.out, result)


if __name__ == "__main__":
    main()
