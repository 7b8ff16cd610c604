"""The paper's Fig. 7 study on this device: full vs reduced observation x small vs large
network, several seeds, one budget each; the curves and the env steps each variant needed
to reach 25 / 50 / 100 % of the curriculum.

    python benchmarks/fig7.py                                 # running_jump, 2 seeds
    python benchmarks/fig7.py --steps 100000000 --max-minutes 3 --seeds 2

Every run gets the same env-step budget (the paper's x axis); `--max-minutes` also caps
each run's wall time (the large network is slower per step), and a run that stopped there
says so in the table (`capped`). Writes benchmarks/results/fig7_<task>.json and
fig7_<task>.png; the runs stay under --sweep-dir (a sweep dir: `mjx-skills plot` and
notebooks/curriculum_curves.ipynb read it; running the same command again continues it).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import sys
import time

import jax
from skills import code_revision  # benchmarks/ is this script's sys.path[0]

from mjx_skills.config import PRESETS, override, with_default_impl
from mjx_skills.logs import read_metrics
from mjx_skills.plots import plot, run_dirs, steps_to_table
from mjx_skills.sweep import cells, run_sweep

RESULTS = pathlib.Path(__file__).parent / "results"


def add_first_stage(table: dict, dirs: list[pathlib.Path], task: str) -> None:
    """The running jump's first stage (no obstacle) ends when the obstacle's top reaches
    the floor: its height, the metrics' curriculum value, turns >= 0. The paper reads from
    Fig. 7 that the small network ends it sooner, so each run and variant of `table` gets
    the env steps it took (None: never)."""
    if task != "running_jump":
        return
    runs = {f"{d.parent.name}/{d.name}": d for d in dirs}
    for group in table.values():
        hit = []
        for key, run in group["runs"].items():
            rows = read_metrics(runs[key])
            at_floor = (r["env_steps"] for r in rows if r.get("curriculum_value", -1.0) >= -1e-6)
            run["steps_to_obstacle"] = next(at_floor, None)
            hit += [run["steps_to_obstacle"]] if run["steps_to_obstacle"] is not None else []
        group["mean_steps_to_obstacle"] = round(sum(hit) / len(hit)) if hit else None
        group["reached_obstacle"] = f"{len(hit)}/{len(group['runs'])}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="running_jump")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--steps", type=int, default=150_000_000, help="env steps per run")
    p.add_argument("--max-minutes", type=float, default=0.0, help="wall cap per run (0: none)")
    p.add_argument("--preset", default="gpu", choices=sorted(PRESETS))
    p.add_argument("--num-envs", type=int, dest="num_envs")
    p.add_argument("--sweep-dir", type=pathlib.Path, default=pathlib.Path("runs/fig7"))
    p.add_argument("--out-dir", type=pathlib.Path, default=RESULTS)
    a = p.parse_args()

    base = override(
        PRESETS[a.preset],
        task=a.task,
        total_steps=a.steps,
        max_minutes=a.max_minutes,
        **{"ppo.num_envs": a.num_envs},
    )
    base = with_default_impl(base, len(jax.local_devices()))
    grid = cells(["full", "reduced"], ["small", "large"], a.seeds)
    t0 = time.perf_counter()
    run_sweep(base, a.sweep_dir, grid, say=lambda line: print(line, flush=True))
    minutes = (time.perf_counter() - t0) / 60.0

    a.out_dir.mkdir(parents=True, exist_ok=True)
    figure = a.out_dir / f"fig7_{a.task}.png"
    plot([a.sweep_dir], figure)
    dirs = run_dirs([a.sweep_dir])
    table = steps_to_table(dirs)
    add_first_stage(table, dirs, a.task)
    for group in table.values():
        for run in group["runs"].values():
            run["capped"] = run["env_steps"] < a.steps
    result = {
        "task": a.task,
        "device": jax.devices()[0].device_kind,
        "num_envs": base.ppo.num_envs,
        "impl": base.env.impl,
        "steps_per_run": a.steps,
        "max_minutes_per_run": a.max_minutes,
        "seeds": a.seeds,
        "minutes_total": round(minutes, 2),
        "variants": table,
        "figure": figure.name,
        "command": shlex.join(["python", "benchmarks/fig7.py", *sys.argv[1:]]),
        "commit": code_revision(),
    }
    out = a.out_dir / f"fig7_{a.task}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    for name, group in table.items():
        print(name, group["mean_steps_to"], group["reached"], group.get("mean_steps_to_obstacle"))
    print(f"wrote {out} and {figure}")


if __name__ == "__main__":
    main()
