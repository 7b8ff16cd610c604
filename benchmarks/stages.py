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
changes fork_run.py makes: `task_options`, `settings` (ppo.* and env.* fields that keep the
training state's shapes), `curriculum_metric`, `curriculum_threshold`, `curriculum_window`.
`train_in_stages` trains until the next stage's mu, forks the run in place with that
stage's changes (the policy, optimiser and curriculum carry on; a new metric starts an
empty window) and trains on, all within the config's one time budget. The run dir's
`stages.json` records where each stage began, and lets a stopped run resume.

    python benchmarks/skills.py wall_backflip --recipe benchmarks/recipes/wall_backflip.json
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil
import time
from collections.abc import Callable

from fork_run import fork, forked_config  # benchmarks/, this script's folder

from mjx_skills.config import TrainConfig
from mjx_skills.train import load_run_config, train

STAGES = "stages.json"  # in the run dir: the stages applied so far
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


def load_recipe(path: pathlib.Path) -> Recipe:
    """A recipe file (see the module docstring)."""
    try:
        d = json.loads(pathlib.Path(path).read_text())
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
    if (run_dir / STAGES).exists():
        shutil.copy(run_dir / STAGES, new / STAGES)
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
) -> list[dict]:
    """Train `config` in `run_dir`, applying each stage once mu reaches its from_mu, within
    config.max_minutes (0: no limit) and config.total_steps in all. Returns the stages
    applied, each with the iteration and wall seconds it began at (also in stages.json).

    With `resume`, the run dir's own config and stages.json say where it stands."""
    run_dir = pathlib.Path(run_dir)
    check(config, stages)
    applied = applied_stages(run_dir) if resume else []
    t_start = time.perf_counter()
    for k in range(len(applied), len(stages) + 1):
        stage = stages[k] if k < len(stages) else None
        current = config
        if resume:  # the run's config as saved (a stage may have changed it); this budget
            current = dataclasses.replace(load_run_config(run_dir), total_steps=config.total_steps)
        left = 0.0
        if config.max_minutes:
            left = config.max_minutes - (time.perf_counter() - t_start) / 60.0
            if left <= 0.0:
                break
        current = dataclasses.replace(current, max_minutes=left)
        until = stage.from_mu if stage else None
        row = train(current, run_dir, resume, reporter=reporter, say=say, until_mu=until)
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
