"""What compiling the next stage's iteration while the current stage trains saves a staged
run (train's `then`, Run.iteration_warmup), against forking into a program compiled only
then: the same small staged run with and without, each in a fresh process with JAX's
persistent cache off, so every compile is real.

    python benchmarks/stage_warmup.py [--task wall_backflip] [--envs 16] [--stage-mu 0.6]
                                      [--repeats 1]
                                      [--out benchmarks/results/stage_warmup_cpu.json]

The run: the tiny preset from mu 0.5, every curriculum decision an advance (R_bar far
below any return), one stage at mu 0.6 (`--stage-mu`: later for a stage that outlasts a
compile, as a real one does) that changes a task option (a new program: the
wall backflip's termination penalty, as its recipe's first stage does) and 20 iterations
after it. Same seed, so both arms reach the stage at the same iteration. Recorded per arm:
the whole command's wall time, the first iteration after the fork (`compile_s` of that
row) and the stage before it in iterations/s (what compiling beside it costs there).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time

AFTER = 20  # iterations from the stage on


def measure(arm: str, task: str, envs: int, stage_mu: float, run_dir: pathlib.Path) -> dict:
    """One staged run in this process (a child: see main), stopped AFTER iterations from
    the stage on by a SIGINT, as Ctrl-C would: its iteration is known only once reached."""
    from mjx_skills import logs, stages, train
    from mjx_skills.config import PRESETS, override

    if arm == "off":  # the fork compiles its program itself
        plain = train.train
        stages.train = lambda *a, then=None, **k: plain(*a, **k)
    tiny = PRESETS["tiny"]
    config = override(
        tiny,
        task=task,
        mu_init=0.5,
        curriculum_step=0.02,
        curriculum_threshold=-1e9,
        eval_every=0,
        checkpoint_every=1000,
        total_steps=100_000 * tiny.ppo.env_steps_per_iteration,
        **{"ppo.num_envs": envs},
    )
    recipe = stages.parse_stages(
        [{"from_mu": stage_mu, "task_options": {"termination_penalty": 4.0}}]
    )
    past: list[int] = []

    def count(row: dict) -> None:
        if row["mu"] >= stage_mu - 1e-6:
            past.append(row["iteration"])
            if len(past) == AFTER:
                os.kill(os.getpid(), signal.SIGINT)

    t = time.perf_counter()
    applied = stages.train_in_stages(config, run_dir, recipe, say=lambda _: None, reporter=count)
    wall = time.perf_counter() - t
    rows = {r["iteration"]: r for r in logs.read_metrics(run_dir)}
    k = applied[0]["iteration"]
    return {
        "arm": arm,
        "stage_iteration": k,
        "iterations": max(rows),
        "command_s": round(wall, 2),
        "first_iteration_s": round(rows[1]["compile_s"], 2),
        "stage_0_s_per_iteration": round((rows[k]["wall_s"] - rows[1]["wall_s"]) / (k - 1), 4),
        "first_iteration_after_fork_s": round(rows[k + 1]["compile_s"], 2),
    }


def child(arm: str, args: argparse.Namespace) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, __file__, "--arm", arm, "--run-dir", f"{tmp}/run"]
        cmd += ["--task", args.task, "--envs", str(args.envs), "--stage-mu", str(args.stage_mu)]
        env = os.environ | {"JAX_COMPILATION_CACHE_DIR": ""}  # every compile real
        done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="wall_backflip")
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--stage-mu", type=float, default=0.6, help="from 0.5: 0.02 a decision")
    p.add_argument("--arm", choices=("on", "off"), help=argparse.SUPPRESS)  # a child's
    p.add_argument("--run-dir", type=pathlib.Path, help=argparse.SUPPRESS)
    p.add_argument(
        "--out", type=pathlib.Path, default=pathlib.Path("benchmarks/results/stage_warmup_cpu.json")
    )
    args = p.parse_args()
    if args.arm:
        print(json.dumps(measure(args.arm, args.task, args.envs, args.stage_mu, args.run_dir)))
        return
    rounds = []
    for k in range(args.repeats):  # the arms alternate, so a drift of the load falls on both
        rounds.append({arm: child(arm, args) for arm in ("off", "on")})
        print(f"round {k + 1}/{args.repeats}: {json.dumps(rounds[-1])}", flush=True)
    keys = ("command_s", "stage_0_s_per_iteration", "first_iteration_after_fork_s")
    med = {
        arm: {key: statistics.median(r[arm][key] for r in rounds) for key in keys}
        for arm in ("off", "on")
    }
    result = {
        "what": "a staged run forking into a new program, its next stage compiled beside the"
        " current one (on) or at the fork (off); fresh processes, no persistent cache",
        "task": args.task,
        "envs": args.envs,
        "stage_mu": args.stage_mu,
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "command": " ".join(["python", "benchmarks/stage_warmup.py", *sys.argv[1:]]),
        "date": time.strftime("%Y-%m-%d"),
        "rounds": rounds,
        "median": med,
        "off_over_on": {key: round(med["off"][key] / med["on"][key], 2) for key in keys},
    }
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["median"] | {"off_over_on": result["off_over_on"]}, indent=1))


if __name__ == "__main__":
    main()
