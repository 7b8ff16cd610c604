"""What JAX's persistent compilation cache saves a command (mjx-skills turns it on by
default: cli.use_compile_cache), measured here as a user meets it: whole `mjx-skills`
commands in fresh processes, with no cache, then twice with an empty one (cold, then warm).

    python benchmarks/compile_cache.py [--task locomotion] [--steps 20480] [--repeats 1]
                                       [--out benchmarks/results/compile_cache_cpu.json]

For `train` it records the wall time of the command and the run's `compile_s` (its first
iteration, from metrics.jsonl); for `train --resume` (a few more iterations) and `eval`
the wall time. Each arm runs in its own temporary dir, so no run or cache is shared by
accident; the repeats interleave the arms, so a drift of the machine's load falls on all.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time

ARMS = ("none", "cold", "warm")


def mjx_skills(args: list[str], cache: str) -> float:
    """Run one `mjx-skills` command with the cache dir `cache` ('' = off); its wall time."""
    env = os.environ | {"JAX_COMPILATION_CACHE_DIR": cache}
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "mjx_skills.cli", *args],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    return time.perf_counter() - t


def first_compile_s(run_dir: pathlib.Path) -> float:
    with open(run_dir / "metrics.jsonl") as f:
        return json.loads(f.readline())["compile_s"]


def one_round(task: str, steps: int) -> dict:
    """Every arm once: train, resume for as many steps again, eval."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        cache = root / "cache"
        for arm in ARMS:
            run = root / f"run_{arm}"
            dir_ = "" if arm == "none" else str(cache)
            train = ["train", task, "--steps", str(steps), "--run-dir", str(run)]
            out[arm] = {
                "train_s": mjx_skills(train, dir_),
                "compile_s": first_compile_s(run),
                "resume_s": mjx_skills(
                    ["train", "--resume", str(run), "--steps", str(2 * steps)], dir_
                ),
                "eval_s": mjx_skills(["eval", str(run), "--episodes", "64"], dir_),
            }
    return out


def summary(rounds: list[dict]) -> dict:
    """The median of each measure per arm, and none / warm for each."""
    keys = rounds[0]["none"].keys()
    med = {a: {k: round(statistics.median(r[a][k] for r in rounds), 2) for k in keys} for a in ARMS}
    return med | {"none_over_warm": {k: round(med["none"][k] / med["warm"][k], 2) for k in keys}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="locomotion")
    p.add_argument("--steps", type=int, default=20480)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument(
        "--out",
        type=pathlib.Path,
        default=pathlib.Path("benchmarks/results/compile_cache_cpu.json"),
    )
    args = p.parse_args()
    if args.steps <= 0 or args.repeats <= 0:
        p.error("--steps and --repeats must be positive")
    rounds = []
    for k in range(args.repeats):
        rounds.append(one_round(args.task, args.steps))
        print(f"round {k + 1}/{args.repeats}: {json.dumps(rounds[-1])}", flush=True)
    result = {
        "what": "mjx-skills commands in fresh processes: no cache, an empty one, the same again",
        "task": args.task,
        "steps": args.steps,
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "command": " ".join(["python", "benchmarks/compile_cache.py", *sys.argv[1:]]),
        "date": time.strftime("%Y-%m-%d"),
        "rounds": rounds,
        **summary(rounds),
    }
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(summary(rounds), indent=1))


if __name__ == "__main__":
    main()
