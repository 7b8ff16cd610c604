"""Task registry: one module per task, each exporting `TASK` (its default form) and, where
the task takes options (e.g. the obstacle's target height), `make(**options)`."""

from __future__ import annotations

import inspect
from collections.abc import Mapping

from mjx_skills.task import Task
from mjx_skills.tasks import (
    backflip,
    barrel_roll,
    double_jump,
    locomotion,
    running_jump,
    wall_backflip,
)

_MODULES = (locomotion, backflip, barrel_roll, running_jump, double_jump, wall_backflip)
TASKS: dict[str, Task] = {m.TASK.name: m.TASK for m in _MODULES}
_MAKERS = {m.TASK.name: getattr(m, "make", None) for m in _MODULES}


def task_options(name: str) -> dict[str, float]:
    """The options a task takes, with their defaults ({} for none)."""
    make = _MAKERS[get_task(name).name]
    if make is None:
        return {}
    return {k: p.default for k, p in inspect.signature(make).parameters.items()}


def get_task(name: str, options: Mapping[str, float] | None = None) -> Task:
    """The task `name`, built with `options` (see `task_options`) when given."""
    try:
        task = TASKS[name]
    except KeyError:
        raise ValueError(
            f"unknown task {name!r}; known tasks: {', '.join(sorted(TASKS))}"
        ) from None
    if not options:
        return task
    known = task_options(name)
    unknown = sorted(set(options) - set(known))
    if unknown:
        takes = ", ".join(known) if known else "none"
        raise ValueError(f"task {name!r} has no option {unknown[0]!r} (options: {takes})")
    return _MAKERS[name](**options)
