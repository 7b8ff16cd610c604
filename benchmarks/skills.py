"""Train skills to mu = 1 on this device, evaluate each 1000 episodes at mu = 1, and
record the results in benchmarks/results/skills.json (--out; one entry per task, replaced
on a rerun) with each run's curriculum curve as <task>_curriculum.png beside it. Both the
final checkpoint and the run's best one (see train.py) are evaluated.

    python benchmarks/skills.py backflip barrel_roll            # the default time budgets
    python benchmarks/skills.py running_jump --minutes 15 --seed 1
    python benchmarks/skills.py backflip running_jump=11   # TASK=MINUTES: that task's budget
    python benchmarks/skills.py backflip --set ppo.learning_rate=1e-3   # any config field
    python benchmarks/skills.py running_jump --task-option contact_cost=0   # a task option
    python benchmarks/skills.py wall_backflip --recipe wall_backflip

A recipe (mjx_skills/stages.py) gives the preset, settings and task options to start from
and the stages at which they change as mu climbs; --preset, --set and --task-option given
as well go over the recipe's starting ones.

Each run stops at its time budget (the issue's targets: flips 5 min, running jump 15,
double jump and wall backflip 30) or its step budget, with a checkpoint; the run dirs
stay under --runs-dir for `mjx-skills render` and `mjx-skills eval`.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import pathlib
import shlex
import shutil
import subprocess
import sys

import jax

from mjx_skills import logs
from mjx_skills.cli import parse_task_option
from mjx_skills.config import PRESETS, TrainConfig, override
from mjx_skills.curricula import threshold
from mjx_skills.evaluate import evaluate_run
from mjx_skills.stages import check, load_recipe, starting_config, train_in_stages
from mjx_skills.train import train

MINUTES = {
    "locomotion": 5.0,
    "backflip": 5.0,
    "barrel_roll": 5.0,
    "running_jump": 15.0,
    "double_jump": 30.0,
    "wall_backflip": 30.0,
}
RESULTS = pathlib.Path(__file__).parent / "results"


def minutes_to_mu_1(rows: list[dict]) -> float | None:
    """Wall minutes at the first iteration that ended with mu = 1 (None: never)."""
    first = milestones(rows)["mu_1"]
    return first and first["minutes"]


# the curriculum values between 0 and 1 whose first iteration a row records
# (`milestones_extra`): where a run slowed shows there, not only where it began and ended
MU_MARKS = (0.3, 0.5, 0.6, 0.7, 0.8, 0.9)


def _first(rows: list[dict], reached) -> dict | None:
    """The first row whose mu `reached(mu)`, as its iteration and wall minutes."""
    row = next((r for r in rows if reached(r["mu"])), None)
    return row and {"iteration": row["iteration"], "minutes": round(row["wall_s"] / 60.0, 2)}


def milestones(rows: list[dict]) -> dict[str, dict | None]:
    """The first iteration (and its wall minutes) where mu left 0 and where it reached 1.
    Iterations, not minutes, compare runs that shared a GPU (gpu_skills.sh's named jobs)."""
    # the rule's own tolerance: runs from before it landed on 1.0 stopped at 0.999997
    at_one = _first(rows, lambda mu: mu >= 1.0 - threshold.ON_TOP)
    return {"mu_first_step": _first(rows, lambda mu: mu > 0.0), "mu_1": at_one}


def milestones_at(rows: list[dict], marks=MU_MARKS) -> dict[str, dict]:
    """The first iteration at or past each of `marks` (within the rule's tolerance), for
    the marks reached."""
    reached = {f"mu_{m:g}": _first(rows, lambda mu, m=m: mu >= m - threshold.ON_TOP) for m in marks}
    return {name: first for name, first in reached.items() if first}


def parse_task(spec: str) -> tuple[str, float | None]:
    """`backflip` or `backflip=4.5` (a time budget in minutes for that task)."""
    task, _, minutes = spec.partition("=")
    return task, float(minutes) if minutes else None


def add_set_argument(p: argparse.ArgumentParser, help: str) -> None:
    """`--set NAME=VALUE` (repeatable) into `settings`, a list of (name, value)."""
    p.add_argument(
        "--set",
        type=parse_setting,
        action="append",
        default=[],
        dest="settings",
        metavar="NAME=VALUE",
        help=help,
    )


def parse_setting(spec: str) -> tuple[str, object]:
    """`ppo.learning_rate=1e-3` as ("ppo.learning_rate", 0.001): the value as a Python
    literal where it reads as one (numbers, True), else the text ("large")."""
    name, sep, text = spec.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {spec!r}")
    try:
        return name, ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return name, text


def progress_line(task: str, row: dict) -> str:
    """One short line per reported iteration: enough to follow a run from a log tail."""

    def num(key: str) -> str:
        value = row.get(key)
        return "-" if value is None else f"{value:.2f}"

    extra = " ".join(
        f"{k.removeprefix('episode/')}={num(k)}"
        for k in sorted(row)
        if k.startswith("episode/") and not k.endswith("_max")
    )
    return (
        f"[{task}] it {row['iteration']} {row['env_steps'] / 1e6:.1f}M steps "
        f"{row['wall_s']:.0f}s {row['steps_per_s'] / 1e3:.0f}k/s mu={row['mu']:.2f} "
        f"return={num('episode_return')} success={num('success_rate')} {extra}"
    )


def task_config(spec: str, a: argparse.Namespace) -> tuple[TrainConfig, dict]:
    """The config a task's run starts with, and the settings that made it: the preset,
    the recipe's settings and options, then the command line's over them."""
    task, task_minutes = parse_task(spec)
    recipe = a.recipe
    preset = a.preset or (recipe and recipe.preset) or "gpu"
    base = override(
        PRESETS[preset],
        seed=a.seed,
        total_steps=a.steps,
        max_minutes=task_minutes or a.minutes or MINUTES.get(task, 15.0),
    )
    given = {"ppo.num_envs": a.num_envs} | dict(a.settings)  # --set ppo.num_envs=N wins
    config = starting_config(
        base, task, recipe, dict(a.task_options), given, len(jax.local_devices())
    )
    settings = (recipe.settings if recipe else {}) | dict(a.settings)
    return config, settings


def run_one(spec: str, a: argparse.Namespace) -> dict:
    task, recipe = parse_task(spec)[0], a.recipe
    config, settings = task_config(spec, a)
    minutes = config.max_minutes
    run_dir = a.runs_dir / task
    if run_dir.exists():
        shutil.rmtree(run_dir)

    def report(row: dict) -> None:
        if row["iteration"] % max(1, a.report_every) == 0:
            print(progress_line(task, row), flush=True)

    say = lambda line: print(f"[{task}] {line}", flush=True)  # noqa: E731
    if recipe:
        applied = train_in_stages(config, run_dir, recipe.stages, say=say, reporter=report)
    else:
        train(config, run_dir, say=say, reporter=report)
    rows = logs.read_metrics(run_dir)
    ev = evaluate_run(run_dir, mu=1.0, episodes=a.episodes, seed=a.seed)
    best = evaluate_run(run_dir, mu=1.0, episodes=a.episodes, seed=a.seed, best=True)
    # the final checkpoint's sampled actions (what training rolls out), at mu = 1 and at the
    # mu it reached: a skill the policy's mode misses can show here
    final_mu = round(rows[-1]["mu"], 4)
    sampled = {
        f"mu_{mu:g}": round(
            evaluate_run(
                run_dir, mu=mu, episodes=a.episodes, seed=a.seed, write=False, stochastic=True
            )["success_rate"],
            4,
        )
        for mu in sorted({1.0, final_mu})
    }
    mode_at_final_mu = ev["success_rate"]  # at mu = 1: the evaluation above
    if final_mu != 1.0:
        at = evaluate_run(run_dir, mu=final_mu, episodes=a.episodes, seed=a.seed, write=False)
        mode_at_final_mu = at["success_rate"]
    best_row = next(r for r in rows if r["iteration"] == best["checkpoint"])
    spec_value = f"{ev['curriculum_value']:g} {ev['curriculum_unit']}"
    if (run_dir / logs.CURVE).exists():
        shutil.copy(run_dir / logs.CURVE, a.out.parent / f"{task}_curriculum.png")
    command = f"python benchmarks/skills.py {task} --minutes {minutes:g} --seed {a.seed}"
    if a.num_envs:
        command += f" --num-envs {a.num_envs}"
    if a.recipe_file:
        command += f" --recipe {a.recipe_file}"
    if a.preset:
        command += f" --preset {a.preset}"
    command += "".join(f" --set {name}={value}" for name, value in a.settings)
    command += "".join(f" --task-option {k}={v:g}" for k, v in config.task_options)
    return {
        "task": task,
        "device": jax.devices()[0].device_kind,
        "target": spec_value,
        "success_rate": round(ev["success_rate"], 4),
        "episodes": ev["episodes"],
        "eval_return": round(ev["return"], 3),
        "final_mu": final_mu,
        "success_rate_at_final_mu": round(mode_at_final_mu, 4),
        "sampled_success_rate": sampled,
        # best/ (train.target_score: success at mu = 1, else progress), evaluated the same
        "best": {
            "success_rate": round(best["success_rate"], 4),
            "eval_return": round(best["return"], 3),
            "iteration": best["checkpoint"],
            "minutes": round(best_row["wall_s"] / 60.0, 2),
            "mu": round(best_row["mu"], 4),
        },
        "minutes_to_mu_1": minutes_to_mu_1(rows),
        "milestones": milestones(rows),
        "milestones_extra": milestones_at(rows),
        "iterations": rows[-1]["iteration"],
        "minutes_total": round(rows[-1]["wall_s"] / 60.0, 2),
        "env_steps": rows[-1]["env_steps"],
        "seed": a.seed,
        "num_envs": config.ppo.num_envs,
        "impl": config.env.impl,
        "settings": settings,
        "task_options": dict(config.task_options),
        "command": command,
        "commit": code_revision(),
    } | ({"stages": applied} if recipe else {})


def code_revision() -> str | None:
    """The commit the measured code is at: $MJX_SKILLS_REVISION where the caller set it,
    else git's. gpu_skills.sh sets it from the REVISION file that travels with the tree:
    the GPU machine's copy carries the last *landed* .git with this session's commits as
    a working tree, so git there names the wrong commit (it said 8a93e60 for 8b64986)."""
    if os.environ.get("MJX_SKILLS_REVISION"):
        return os.environ["MJX_SKILLS_REVISION"]
    root = pathlib.Path(__file__).resolve().parent.parent
    try:
        done = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
        )
    except OSError:
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def merge(path: pathlib.Path, entries: list[dict]) -> list[dict]:
    """The results file with these tasks' entries replaced (others kept)."""
    old = json.loads(path.read_text()) if path.exists() else []
    done = {e["task"] for e in entries}
    return [e for e in old if e["task"] not in done] + entries


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("tasks", nargs="+", help="TASK or TASK=MINUTES")
    p.add_argument("--minutes", type=float, help="time budget per task (default: per task)")
    p.add_argument("--steps", type=int, default=2_000_000_000, help="step budget per task")
    p.add_argument("--num-envs", type=int, dest="num_envs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", choices=sorted(PRESETS), help="default: the recipe's, else gpu")
    p.add_argument(
        "--recipe",
        dest="recipe_file",
        help="train in stages: a shipped recipe's name (curricula/recipes/) or a file",
    )
    add_set_argument(p, "a config field for every task, e.g. ppo.num_epochs=8 (repeatable)")
    p.add_argument(
        "--task-option",
        type=parse_task_option,
        action="append",
        default=[],
        dest="task_options",
        metavar="NAME=VALUE",
        help="a task option for every task, e.g. contact_cost=0 (see `mjx-skills tasks`)",
    )
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--report-every", type=int, default=25, help="iterations between log lines")
    p.add_argument("--runs-dir", type=pathlib.Path, default=pathlib.Path("runs/skills"))
    p.add_argument("--out", type=pathlib.Path, default=RESULTS / "skills.json")
    a = p.parse_args()
    repo = pathlib.Path(__file__).resolve().parent.parent
    if (
        a.recipe_file
        and not pathlib.Path(a.recipe_file).exists()
        and (repo / a.recipe_file).exists()
    ):
        a.recipe_file = repo / a.recipe_file  # a file from the repo root: this runs from /tmp
    try:
        a.recipe = load_recipe(a.recipe_file) if a.recipe_file else None
    except ValueError as e:
        p.exit(2, f"skills.py: {e}\n")
    for spec in a.tasks:  # every run's settings, and a recipe's at each stage, before any runs
        task = parse_task(spec)[0]
        if a.recipe and task != a.recipe.task:
            p.exit(2, f"skills.py: recipe {a.recipe_file} is for {a.recipe.task}, not {task}\n")
        try:
            config = task_config(spec, a)[0]
            config.validate()
            check(config, a.recipe.stages if a.recipe else ())
        except ValueError as e:
            p.exit(2, f"skills.py: {task}: {e}\n")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    entries = []
    for task in a.tasks:
        entries.append(run_one(task, a))
        print(json.dumps(entries[-1]), flush=True)
        a.out.write_text(json.dumps(merge(a.out, entries), indent=2) + "\n")
    print(f"wrote {a.out} ({shlex.join(sys.argv)})")


if __name__ == "__main__":
    main()
