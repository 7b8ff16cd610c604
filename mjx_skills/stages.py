"""Train in stages: settings that change as the curriculum climbs, in one command.

A skill can need one setting to find its motion and another to keep it as the help fades.
The wall backflip reached mu = 1 on the CPU only through a lineage of forks
(benchmarks/results/NOTES.md): wide sampling noise to find the flip, a cap on it once
found, a cheaper fall past the wall's first climb, a gate on landed flips instead of the
return near the vertical wall, and a gentler rate at the end. Its last stage's settings
from scratch find no flip at all (skills.json, wall_backflip `previous`). A recipe writes
such a lineage down, so one command replays it:

    {"task": "wall_backflip", "preset": "flip",
     "settings": {"curriculum_threshold": 5.0, "ppo.max_action_std": 0.3},
     "task_options": {"termination_penalty": 10},
     "stages": [{"from_mu": 0.16, "task_options": {"termination_penalty": 4}},
                {"from_mu": 0.7, "curriculum_metric": "landed_flip",
                 "curriculum_threshold": 0.25}]}

A stage's keys are `from_mu` (where it starts, increasing from stage to stage) and the
changes a fork makes (mjx_skills/fork.py): `task_options`, `settings` (ppo.* and env.*
fields that keep the training state's shapes), `curriculum_metric`, `curriculum_threshold`,
`curriculum_window`.
`train_in_stages` trains until the next stage's mu, forks the run in place with that
stage's changes (the policy, optimiser and curriculum carry on; a new metric starts an
empty window) and trains on, all within the config's one time budget. The run dir's
`stages.json` records where each stage began, and its `recipe.json` the stages, so
`--resume` carries a stopped run on through the stages still to come.

Recipes ship in curricula/recipes/ (found by name) or come as a file:

    mjx-skills train wall_backflip --recipe wall_backflip
    python benchmarks/skills.py wall_backflip --recipe wall_backflip
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil
import time
from collections.abc import Callable

from mjx_skills import curricula
from mjx_skills.config import TrainConfig, override, with_default_impl
from mjx_skills.fork import fork, forked_config
from mjx_skills.train import load_run_config, prepare_run_dir, train

RECIPES = pathlib.Path(curricula.__file__).parent / "recipes"  # the shipped ones
STAGES = "stages.json"  # in the run dir: the stages applied so far
PLAN = "recipe.json"  # in the run dir: all its stages, so that a resume knows what comes
# what a resume may change (and max_minutes, a budget per command)
RESUMABLE = ("total_steps", "eval_every", "checkpoint_every", "until_success")
RECIPE_KEYS = {"task", "preset", "settings", "task_options", "stages"}


@dataclasses.dataclass(frozen=True)
class Stage:
    """The changes that apply once the curriculum reaches `from_mu`."""

    from_mu: float
    task_options: dict = dataclasses.field(default_factory=dict)
    settings: dict = dataclasses.field(default_factory=dict)
    curriculum_metric: str | None = None
    curriculum_threshold: float | None = None
    curriculum_window: float | None = None

    def apply(self, config: TrainConfig) -> TrainConfig:
        """`config` as fork_in_place changes it for this stage (to check a recipe early)."""
        return forked_config(
            config,
            self.task_options,
            self.settings,
            curriculum_metric=self.curriculum_metric,
            curriculum_threshold=self.curriculum_threshold,
            curriculum_window=self.curriculum_window,
        )


@dataclasses.dataclass(frozen=True)
class Recipe:
    task: str
    preset: str | None
    settings: dict
    task_options: dict
    stages: tuple[Stage, ...]


def parse_stages(items: list) -> tuple[Stage, ...]:
    """Stages from a recipe's list, with one clear ValueError for what is wrong."""
    if not isinstance(items, list):
        raise ValueError("a recipe's stages must be a list")
    stages, names = [], {f.name for f in dataclasses.fields(Stage)}
    for i, item in enumerate(items):
        if not isinstance(item, dict) or "from_mu" not in item:
            raise ValueError(f"stage {i} must be an object with from_mu")
        unknown = set(item) - names
        if unknown:
            raise ValueError(f"stage {i}: unknown key(s) {', '.join(sorted(unknown))}")
        stage = Stage(**item)
        if not (isinstance(stage.from_mu, (int, float)) and 0.0 < stage.from_mu <= 1.0):
            raise ValueError(f"stage {i}: from_mu must be in (0, 1], got {stage.from_mu}")
        if stages and stage.from_mu <= stages[-1].from_mu:
            raise ValueError(
                f"stage {i}: from_mu must increase, got {stage.from_mu} after {stages[-1].from_mu}"
            )
        if not all(name.startswith(("ppo.", "env.")) for name in stage.settings):
            raise ValueError(f"stage {i}: settings take ppo.* and env.* fields")
        stages.append(stage)
    return tuple(stages)


def shipped_recipes() -> dict[str, str]:
    """The recipes in curricula/recipes/, by name: the task each trains."""
    return {p.stem: json.loads(p.read_text())["task"] for p in sorted(RECIPES.glob("*.json"))}


def recipe_path(name_or_path: str | pathlib.Path) -> pathlib.Path:
    """A recipe file as given, else the shipped recipe of that name (curricula/recipes/)."""
    path = pathlib.Path(name_or_path)
    if path.is_file() or path.suffix:  # a run dir named like a recipe is no recipe
        return path
    shipped = RECIPES / f"{path}.json"
    if not shipped.exists():
        names = ", ".join(sorted(p.stem for p in RECIPES.glob("*.json")))
        raise ValueError(f"no recipe {str(path)!r}: give a file or one of {names}")
    return shipped


def load_recipe(name_or_path: str | pathlib.Path) -> Recipe:
    """A recipe by name or file (see the module docstring)."""
    path = recipe_path(name_or_path)
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"cannot read recipe {path}: {e}") from None
    if not isinstance(d, dict) or "task" not in d:
        raise ValueError(f"recipe {path} must be an object with a task")
    unknown = set(d) - RECIPE_KEYS
    if unknown:
        raise ValueError(f"recipe {path}: unknown key(s) {', '.join(sorted(unknown))}")
    return Recipe(
        task=d["task"],
        preset=d.get("preset"),
        settings=dict(d.get("settings", {})),
        task_options=dict(d.get("task_options", {})),
        stages=parse_stages(d.get("stages", [])),
    )


def starting_config(
    preset: TrainConfig,
    task: str,
    recipe: Recipe | None,
    options: dict,
    settings: dict,
    num_devices: int = 1,
) -> TrainConfig:
    """The config a run starts from: the preset, the recipe's settings and task options,
    then the options and settings given over them (a setting of None is not given), on
    this machine's default MJX impl where none of them names one. The one place this
    order lives: `mjx-skills train --recipe` and benchmarks/skills.py."""
    given = {name: value for name, value in settings.items() if value is not None}
    all_options = (recipe.task_options if recipe else {}) | options
    all_settings = (recipe.settings if recipe else {}) | given
    config = override(preset, task=task, task_options=tuple(all_options.items()), **all_settings)
    return config if "env.impl" in all_settings else with_default_impl(config, num_devices)


def planned_stages(run_dir: pathlib.Path) -> tuple[Stage, ...] | None:
    """The stages a staged run was started with (None: not a staged run)."""
    path = pathlib.Path(run_dir) / PLAN
    if not path.exists():
        return None
    try:
        return parse_stages(json.loads(path.read_text())["stages"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path} is unreadable: {e}") from None


def check(config: TrainConfig, stages: tuple[Stage, ...]) -> None:
    """Validate the config each stage will train with, before any training."""
    for stage in stages:
        config = stage.apply(config)
        config.validate()


def applied_stages(run_dir: pathlib.Path) -> list[dict]:
    path = pathlib.Path(run_dir) / STAGES
    return json.loads(path.read_text()) if path.exists() else []


def fork_in_place(run_dir: pathlib.Path, stage: Stage) -> dict:
    """Fork `run_dir` into itself with the stage's changes; the old dir goes only once the
    new one is whole, so a failure leaves the run as it was."""
    new = run_dir.with_name(run_dir.name + ".next")
    old = run_dir.with_name(run_dir.name + ".old")
    shutil.rmtree(new, ignore_errors=True)
    shutil.rmtree(old, ignore_errors=True)
    started = fork(
        run_dir,
        new,
        None,
        stage.task_options,
        settings=stage.settings,
        metric=stage.curriculum_metric,
        r_bar=stage.curriculum_threshold,
        window=stage.curriculum_window,
    )
    for name in (STAGES, PLAN):
        if (run_dir / name).exists():
            shutil.copy(run_dir / name, new / name)
    run_dir.rename(old)
    new.rename(run_dir)
    shutil.rmtree(old)
    return started


def train_in_stages(
    config: TrainConfig,
    run_dir: pathlib.Path,
    stages: tuple[Stage, ...],
    resume: bool = False,
    say: Callable[[str], None] = print,
    reporter: Callable[[dict], None] | None = None,
    devices=None,
) -> list[dict]:
    """Train `config` in `run_dir`, applying each stage once mu reaches its from_mu, within
    config.max_minutes (0: no limit) and config.total_steps in all. Returns the stages
    applied, each with the iteration and wall seconds it began at (also in stages.json).

    With `resume`, the run dir's own config and stages.json say where it stands; a new
    run's dir gets recipe.json first, so a resume after any stop knows its stages."""
    run_dir = pathlib.Path(run_dir)
    check(config, stages)
    applied = applied_stages(run_dir) if resume else []
    if not resume:
        prepare_run_dir(run_dir, config)  # refuses a dir that holds a run: nothing is lost
        plan = {"stages": [dataclasses.asdict(stage) for stage in stages]}
        (run_dir / PLAN).write_text(json.dumps(plan, indent=1) + "\n")
    t_start = time.perf_counter()
    for k in range(len(applied), len(stages) + 1):
        stage = stages[k] if k < len(stages) else None
        current = config
        if resume:  # the run's config as saved (a stage may have changed it); this budget
            kept = {name: getattr(config, name) for name in RESUMABLE}
            current = dataclasses.replace(load_run_config(run_dir), **kept)
        left = 0.0
        if config.max_minutes:
            left = config.max_minutes - (time.perf_counter() - t_start) / 60.0
            if left <= 0.0:
                break
        current = dataclasses.replace(current, max_minutes=left)
        until = stage.from_mu if stage else None
        then = stage.apply if stage else None  # the fork's config: compiled while this trains
        row = train(
            current,
            run_dir,
            resume,
            devices,
            reporter,
            say,
            until_mu=until,
            saved=resume,
            then=then,
        )
        resume = True
        if stage is None or not row.get("reached_until_mu"):
            break  # the last stage ran to the end; or a signal, time or steps stopped it
        started = fork_in_place(run_dir, stage)
        applied.append(
            {
                "stage": k,
                "from_mu": stage.from_mu,
                "iteration": started["iteration"],
                "wall_s": row["wall_s"],
                "mu": row["mu"],
            }
        )
        (run_dir / STAGES).write_text(json.dumps(applied, indent=1) + "\n")
        say(
            f"stage {k} from mu {stage.from_mu:g} at iteration {started['iteration']}: "
            f"{describe(stage)}"
        )
    return applied


def describe(stage: Stage) -> str:
    changes = stage.task_options | stage.settings
    for name in ("curriculum_metric", "curriculum_threshold", "curriculum_window"):
        if getattr(stage, name) is not None:
            changes[name] = getattr(stage, name)
    return ", ".join(f"{k}={v}" for k, v in changes.items()) or "no changes"
