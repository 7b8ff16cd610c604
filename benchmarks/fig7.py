"""The paper's Fig. 7 study on this device: full vs reduced observation x small vs large
network, several seeds, one budget each; the curves and the env steps each variant needed
to reach 25 / 50 / 100 % of the curriculum.

    python benchmarks/fig7.py                                 # running_jump, 2 seeds
    python benchmarks/fig7.py --steps 100000000 --max-minutes 3 --seeds 2
    python benchmarks/fig7.py --obs full --steps 250000000 --archive DIR_FO   # a part
    python benchmarks/fig7.py --obs full --net small --seeds 1 --first-seed 1   # one cell
    python benchmarks/fig7.py --report DIR_FO DIR_RO          # the parts as one study
    python benchmarks/fig7.py --report DIR... --budget 120000000   # cut at a common budget

Every run gets the same env-step budget (the paper's x axis); `--max-minutes` also caps
each run's training time after its first iteration (the large network is slower per
step), and a run that stopped there says so in the table (`capped`). Writes
benchmarks/results/fig7_<task>.json and fig7_<task>.png; the runs stay under --sweep-dir
(a sweep dir: `mjx-skills plot` and notebooks/curriculum_curves.ipynb read it; running
the same command again continues it).

A study longer than one sitting on the GPU runs as parts (`--obs`, `--net`: a part of the
grid, into its own sweep dir, with its `part.json`); `--archive DIR` keeps a part small
enough to commit (each run's config and its metrics gzipped, rounded to 5 significant
digits, only the columns the figure, the table and the notebooks read), and `--report`
builds the study from parts with equal budgets, without training; with `--budget N`, from
the first N env steps of parts trained at least that long (parts whose runs met
--max-minutes at different steps, joined at the smallest).
"""

from __future__ import annotations

import argparse
import datetime
import gzip
import json
import pathlib
import shlex
import shutil
import sys
import tempfile
import time

from skills import code_revision  # benchmarks/ is this script's sys.path[0]

from mjx_skills.config import PRESETS, override, with_default_impl
from mjx_skills.logs import CONFIG, METRICS, read_metrics
from mjx_skills.plots import (
    FRACTIONS,
    SWEEP_INDEX,
    mean_over_reached,
    plot,
    run_dirs,
    run_key,
    steps_to_table,
)
from mjx_skills.sweep import cells, run_sweep
from mjx_skills.tasks import get_task

RESULTS = pathlib.Path(__file__).parent / "results"
PART = "part.json"  # what trained a sweep dir: device, impl, minutes, command, commit
# the metrics columns an archived run keeps, and those under KEPT_PREFIXES: the reward
# terms and the evaluations (`plot --y success`, the notebooks' success curves)
KEPT_PREFIXES = ("reward/", "eval/", "eval_mu1/")
KEPT = (
    "iteration",
    "env_steps",
    "wall_s",
    "steps_per_s",
    "compile_s",
    "mu",
    "curriculum_value",
    "curriculum_success",
    "curriculum_return",
    "episode_return",
    "success_rate",
    "episode_length",
)


def _mean(values: list[float | None]) -> float | None:
    """The mean to 4 decimals; None where there is none or a value is missing."""
    if not values or None in values:
        return None
    return round(sum(values) / len(values), 4)


def steps_to_value(rows: list[dict], value: float) -> int | None:
    """The env steps of the first metrics row whose curriculum value is at least `value`
    (None: never)."""
    hits = (r["env_steps"] for r in rows if r.get("curriculum_value", -1e9) >= value - 1e-6)
    return next(hits, None)


def add_first_stage(table: dict, dirs: list[pathlib.Path], task: str) -> None:
    """The running jump's first stage (no obstacle) ends when the obstacle's top reaches
    the floor: its height, the metrics' curriculum value, turns >= 0. The paper reads from
    Fig. 7 that the small network ends it sooner, so each run and variant of `table` gets
    the env steps it took (None: never)."""
    if task != "running_jump":
        return
    runs = {run_key(d): d for d in dirs}
    for group in table.values():
        for key, run in group["runs"].items():
            run["steps_to_obstacle"] = steps_to_value(read_metrics(runs[key]), 0.0)
        steps = [run["steps_to_obstacle"] for run in group["runs"].values()]
        group["mean_steps_to_obstacle"], group["reached_obstacle"] = mean_over_reached(steps)


def add_target_fractions(table: dict, dirs: list[pathlib.Path]) -> None:
    """The env steps each run took to raise the curriculum's value to 25 / 50 / 100 % of
    its target (the value at mu = 1: the running jump's 0.40 m), `steps_to_target`, with
    each variant's mean over the runs that got there; and where each run ended,
    `final_value`, with each variant's mean. steps_to counts fractions of mu instead; the
    two differ where the value starts away from 0 (the obstacle, at -0.05 m, is 0.0625 m
    high at mu 0.25, and 25 % of 0.40 m comes at mu 0.33)."""
    runs = {run_key(d): d for d in dirs}
    for group in table.values():
        for key, run in group["runs"].items():
            config = json.loads((runs[key] / CONFIG).read_text())
            spec = get_task(config["task"], dict(config.get("task_options", ()))).curriculum
            target = float(spec.value(1.0))
            rows = read_metrics(runs[key])
            run["target"] = {"value": round(target, 6), "unit": spec.unit}
            # where it got to: the study's reading when a budget ends short of the marks
            run["final_value"] = rows[-1]["curriculum_value"] if rows else None
            run["steps_to_target"] = {f"{f:g}": steps_to_value(rows, f * target) for f in FRACTIONS}
        finals = [run["final_value"] for run in group["runs"].values()]
        group["mean_final_value"] = _mean(finals)
        group["mean_steps_to_target"], group["reached_target"] = {}, {}
        for k in (f"{f:g}" for f in FRACTIONS):
            steps = [run["steps_to_target"][k] for run in group["runs"].values()]
            group["mean_steps_to_target"][k], group["reached_target"][k] = mean_over_reached(steps)


def add_mean_success(table: dict, dirs: list[pathlib.Path]) -> None:
    """Each run's mean training success rate over its rows (at whatever mu it was), and
    its variant's mean: where a variant never moves the curriculum, whether its runs came
    near the rule's bar is the reading left."""
    runs = {run_key(d): d for d in dirs}
    for group in table.values():
        for key, run in group["runs"].items():
            rows = read_metrics(runs[key])  # None where no episode ended in an iteration
            rates = [r["success_rate"] for r in rows if r.get("success_rate") is not None]
            run["mean_success_rate"] = _mean(rates)
        means = [run["mean_success_rate"] for run in group["runs"].values()]
        group["mean_success_rate"] = _mean(means)


def _round(v):
    return float(f"{v:.5g}") if isinstance(v, float) else v


def up_to(rows: list[dict], budget: int | None) -> list[dict]:
    """The rows of a run trained with a budget of `budget` env steps: those before it and
    the first at or past it (all where None). Nothing in training reads the budget until
    it stops, so these are the rows a run given that budget would have logged."""
    if budget is None:
        return rows
    past = next((i for i, r in enumerate(rows) if r["env_steps"] >= budget), len(rows) - 1)
    return rows[: past + 1]


def archive(sweep_dir: pathlib.Path, dest: pathlib.Path, budget: int | None = None) -> None:
    """A copy of `sweep_dir` to commit: its index and part.json, each run's config and
    its metrics.jsonl.gz (the KEPT columns, reward terms and evaluations, 5 significant
    digits; with `budget`, its rows up to that many env steps, `up_to`)."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in (SWEEP_INDEX, PART):
        shutil.copy2(sweep_dir / name, dest / name)
    for run in run_dirs([sweep_dir]):
        out = dest / run.name
        out.mkdir(exist_ok=True)
        shutil.copy2(run / CONFIG, out / CONFIG)
        rows = [
            {k: _round(v) for k, v in r.items() if k in KEPT or k.startswith(KEPT_PREFIXES)}
            for r in up_to(read_metrics(run), budget)
        ]
        text = "".join(json.dumps(r) + "\n" for r in rows)
        (out / (METRICS + ".gz")).write_bytes(gzip.compress(text.encode(), mtime=0))


def _refuse(message: str) -> None:
    """One line and exit code 2, as the CLI's bad input gets."""
    print(f"fig7.py: {message}", file=sys.stderr)
    sys.exit(2)


def read_parts(
    sweeps: list[pathlib.Path], budget: int | None = None
) -> tuple[str, int, list[dict]]:
    """The task, the env-step budget per run and the part.json of each sweep dir; a study
    only compares runs of one task with one budget, so parts that differ are refused, and
    with `budget`, parts trained for fewer steps than it."""
    if len({s.name for s in sweeps}) < len(sweeps):  # their runs are told apart by it
        _refuse(f"two parts share a folder name: {sorted(s.name for s in sweeps)}")
    indexes, parts = [], []
    for s in sweeps:
        if not (s / SWEEP_INDEX).is_file() or not (s / PART).is_file():
            _refuse(f"{s} is not a fig7 sweep dir (no {SWEEP_INDEX} or {PART})")
        indexes.append(json.loads((s / SWEEP_INDEX).read_text()))
        parts.append(json.loads((s / PART).read_text()) | {"sweep": s.name})
    tasks = {i["task"] for i in indexes}
    budgets = {i["total_steps"] for i in indexes}
    if len(tasks) > 1 or (budget is None and len(budgets) > 1):
        _refuse(f"the parts differ in task {sorted(tasks)} or budget {sorted(budgets)}")
    if budget is not None and min(budgets) < budget:
        _refuse(f"--budget {budget} is over a part's budget ({min(budgets)} env steps)")
    return tasks.pop(), budget or budgets.pop(), parts


def wall_minutes(parts: list[dict]) -> float | None:
    """The minutes some part was training: the union of their [started, ended] spans, as
    parts run side by side on one card overlap (None where a part has no span)."""
    spans = sorted((p["started"], p["ended"]) for p in parts if "started" in p)
    if len(spans) < len(parts):
        return None
    total, end = 0.0, float("-inf")
    for a, b in spans:
        total += max(0.0, b - max(a, end))
        end = max(end, b)
    return round(total / 60.0, 2)


def report(
    sweeps: list[pathlib.Path], out_dir: pathlib.Path, budget: int | None = None
) -> pathlib.Path:
    """fig7_<task>.json and .png of the sweep dirs (the parts of one study); with
    `budget`, of their runs' first `budget` env steps, so parts trained with budgets of
    at least that much are one study."""
    task, steps, parts = read_parts(sweeps, budget)
    if budget is not None:
        return _report_up_to(sweeps, out_dir, budget)
    out_dir.mkdir(parents=True, exist_ok=True)
    figure = out_dir / f"fig7_{task}.png"
    plot(sweeps, figure)
    dirs = run_dirs(sweeps)
    table = steps_to_table(dirs)
    add_first_stage(table, dirs, task)
    add_target_fractions(table, dirs)
    add_mean_success(table, dirs)
    for group in table.values():
        for run in group["runs"].values():
            run["capped"] = run["env_steps"] < steps

    def shared(key: str):  # one value where the parts agree, else each part's
        values = [p.get(key) for p in parts]
        return values[0] if len(set(map(str, values))) == 1 else values

    result = {
        "task": task,
        "device": shared("device"),
        "num_envs": shared("num_envs"),
        "impl": shared("impl"),
        "steps_per_run": steps,
        "max_minutes_per_run": shared("max_minutes"),
        "seeds": sorted({json.loads((d / CONFIG).read_text())["seed"] for d in dirs}),
        "minutes_total": round(sum(p["minutes"] for p in parts), 2),
        "minutes_wall": wall_minutes(parts),
        "variants": table,
        "figure": figure.name,
        "parts": parts,
    }
    out = out_dir / f"fig7_{task}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    for name, group in table.items():
        print(
            name,
            group["mean_steps_to_target"],
            group["reached_target"],
            group.get("mean_steps_to_obstacle"),
        )
    print(f"wrote {out} and {figure}")
    return out


def _rewrite_config(run: pathlib.Path, budget: int) -> None:
    """A cut copy's config: the budget it is compared at; no time cap if it got there."""
    config = json.loads((run / CONFIG).read_text()) | {"total_steps": budget}
    rows = read_metrics(run)
    if rows and rows[-1]["env_steps"] >= budget:
        config["max_minutes"] = 0.0
    (run / CONFIG).write_text(json.dumps(config, indent=2) + "\n")


def _report_up_to(sweeps: list[pathlib.Path], out_dir: pathlib.Path, budget: int) -> pathlib.Path:
    """report() of copies of the parts cut at `budget` env steps (archive(), up_to): the
    copies' indexes and run configs say that budget, their part.json the one each trained
    with. A run that got to the budget under a time cap has the cap taken out of its
    copy's config, which it never reached, so runs that differ only in such stopping
    rules are seeds of one variant."""
    with tempfile.TemporaryDirectory() as tmp:
        cut = [pathlib.Path(tmp) / s.name for s in sweeps]
        for s, copy in zip(sweeps, cut, strict=True):
            archive(s, copy, budget)
            for run in run_dirs([copy]):
                _rewrite_config(run, budget)
            index = json.loads((copy / SWEEP_INDEX).read_text())
            part = json.loads((copy / PART).read_text()) | {"trained_steps": index["total_steps"]}
            (copy / PART).write_text(json.dumps(part, indent=2) + "\n")
            (copy / SWEEP_INDEX).write_text(json.dumps(index | {"total_steps": budget}) + "\n")
        return report(cut, out_dir)


def train_part(a: argparse.Namespace) -> None:
    """Train the cells of the grid that --obs and --net name into a.sweep_dir."""
    import jax  # only here: --report runs anywhere

    base = override(
        PRESETS[a.preset],
        task=a.task,
        total_steps=a.steps,
        max_minutes=a.max_minutes,
        eval_every=a.eval_every,
        **{"ppo.num_envs": a.num_envs},
    )
    base = with_default_impl(base, len(jax.local_devices()))
    grid = cells(a.obs.split(","), a.net.split(","), a.seeds, a.first_seed)
    t0, started = time.perf_counter(), time.time()
    run_sweep(base, a.sweep_dir, grid, say=lambda line: print(line, flush=True))
    part = {
        "obs": a.obs,
        "net": a.net,
        "device": jax.devices()[0].device_kind,
        "num_envs": base.ppo.num_envs,
        "impl": base.env.impl,
        "max_minutes": a.max_minutes,
        "eval_every": a.eval_every,
        "minutes": round((time.perf_counter() - t0) / 60.0, 2),
        "started": round(started, 1),  # Unix seconds: parts that ran side by side overlap
        "ended": round(time.time(), 1),
        "command": shlex.join(["python", "benchmarks/fig7.py", *sys.argv[1:]]),
        "commit": code_revision(),
        "date": datetime.date.today().isoformat(),
    }
    (a.sweep_dir / PART).write_text(json.dumps(part, indent=2) + "\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="running_jump")
    p.add_argument("--obs", default="full,reduced", help="the grid's observation variants")
    p.add_argument("--net", default="small,large", help="the grid's networks")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument(
        "--first-seed", type=int, default=0, help="seeds run: first-seed .. first-seed + seeds - 1"
    )
    p.add_argument("--steps", type=int, default=150_000_000, help="env steps per run")
    p.add_argument(
        "--max-minutes", type=float, default=0.0, help="training time cap per run (0: none)"
    )
    # the curves read the training episodes, and the H100 running jump in skills.json spent
    # 19 % of its time after compile (111 of 574 s) on evaluations every 25 iterations, so
    # the study evaluates only at the end
    p.add_argument("--eval-every", type=int, default=0, help="iterations between evaluations")
    p.add_argument("--preset", default="gpu", choices=sorted(PRESETS))
    p.add_argument("--num-envs", type=int, dest="num_envs")
    p.add_argument("--sweep-dir", type=pathlib.Path, default=pathlib.Path("runs/fig7"))
    p.add_argument("--out-dir", type=pathlib.Path, default=RESULTS)
    p.add_argument("--archive", type=pathlib.Path, help="keep the sweep dir, small, here")
    p.add_argument(
        "--report", type=pathlib.Path, nargs="+", help="sweep dirs to report on, no training"
    )
    p.add_argument(
        "--budget",
        type=int,
        help="with --report: the runs' first N env steps (parts with budgets >= N) as one study",
    )
    a = p.parse_args()
    if a.first_seed < 0:
        p.error(f"--first-seed must be >= 0, got {a.first_seed}")
    if a.budget is not None and (not a.report or a.budget < 1):
        p.error("--budget takes a positive number of env steps, with --report")
    if a.report and a.archive and len(a.report) != 1:
        p.error("--archive keeps one sweep dir: give --report one")
    if not a.report:
        train_part(a)
    sweeps = a.report or [a.sweep_dir]
    report(sweeps, a.out_dir, a.budget)  # first: it refuses what is not a fig7 part
    if a.archive:
        archive(sweeps[0], a.archive)
        print(f"kept {sweeps[0]} in {a.archive}")


if __name__ == "__main__":
    main()
