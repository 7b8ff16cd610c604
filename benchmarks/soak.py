"""Soak run: train for a fixed wall time with a checkpoint every minute, and record whether
throughput and device memory stay steady (no growth).

    python benchmarks/soak.py [--minutes 8] [--num-envs 32768] [--out benchmarks/results/soak.json]

The run stops itself with SIGTERM `--minutes` after its first iteration (compilation) has
finished (the trainer's own stop path: it saves a final checkpoint). Per minute of wall
time it records the mean env steps/s and the device's bytes in use / peak bytes in use.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import tempfile
import threading
import time
from collections import defaultdict

import jax

from mjx_skills import checkpoint
from mjx_skills.config import PRESETS, override
from mjx_skills.train import train


def memory() -> dict:
    stats = jax.local_devices()[0].memory_stats() or {}
    return {"in_use": stats.get("bytes_in_use"), "peak": stats.get("peak_bytes_in_use")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=8.0)
    p.add_argument("--num-envs", type=int, default=32768)
    p.add_argument("--task", default="locomotion")
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("benchmarks/results/soak.json"))
    a = p.parse_args()

    config = override(
        PRESETS["gpu"],
        task=a.task,
        total_steps=10**12,
        checkpoint_every=10**9,
        checkpoint_minutes=1.0,
        **{"ppo.num_envs": a.num_envs},
    )
    run_dir = pathlib.Path(tempfile.mkdtemp()) / "soak"
    per_minute: dict[int, list] = defaultdict(list)
    t0 = time.perf_counter()

    started: list[float] = []

    def report(row: dict) -> None:
        if "compile_s" in row:  # the first iteration compiles: the soak clock starts after it
            started.append(time.perf_counter())
            threading.Timer(a.minutes * 60, lambda: os.kill(os.getpid(), signal.SIGTERM)).start()
            return
        minute = int((time.perf_counter() - started[0]) // 60)
        per_minute[minute].append((row["steps_per_s"], memory(), row["iteration"]))

    saves = []
    save = checkpoint.save

    def counting_save(*args, **kwargs):
        saves.append(time.perf_counter() - t0)
        return save(*args, **kwargs)

    checkpoint.save = counting_save  # count every write (only the newest 3 are kept)
    last = train(config, run_dir, reporter=report, say=print)
    minutes = sorted(per_minute)
    summary = [
        {
            "minute": m,
            "iterations": len(per_minute[m]),
            "steps_per_s": round(sum(r[0] for r in per_minute[m]) / len(per_minute[m])),
            "bytes_in_use": per_minute[m][-1][1]["in_use"],
            "peak_bytes_in_use": per_minute[m][-1][1]["peak"],
        }
        for m in minutes
    ]
    full = [s for s in summary if s["minute"] < int(a.minutes)]  # whole minutes only
    first, final = full[0], full[-1]
    result = {
        "device": str(jax.devices()[0].device_kind),
        "jax": jax.__version__,
        "task": a.task,
        "envs": a.num_envs,
        "minutes": round((time.perf_counter() - started[0]) / 60, 2),
        "compile_s": round(started[0] - t0, 1),
        "iterations": last.get("iteration"),
        "env_steps": last.get("env_steps"),
        "checkpoints_written": len(saves),
        "checkpoint_times_s": [round(t, 1) for t in saves],
        "checkpoints_restorable": checkpoint.steps(run_dir),
        "steps_per_s_first_minute": first["steps_per_s"],
        "steps_per_s_last_minute": final["steps_per_s"],
        "peak_mem_bytes_first_minute": first["peak_bytes_in_use"],
        "peak_mem_bytes_last_minute": final["peak_bytes_in_use"],
        "mem_in_use_first_minute": first["bytes_in_use"],
        "mem_in_use_last_minute": final["bytes_in_use"],
        "per_minute": summary,
        "mu_final": last.get("mu"),
        "command": f"python benchmarks/soak.py --minutes {a.minutes:g} --num-envs {a.num_envs}",
        "date": time.strftime("%Y-%m-%d"),
    }
    print(json.dumps(result, indent=1))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
