"""Task registry: one module per task, each exporting `TASK`."""

from __future__ import annotations

from mjx_skills.task import Task
from mjx_skills.tasks import backflip, barrel_roll, locomotion

TASKS: dict[str, Task] = {t.name: t for t in (locomotion.TASK, backflip.TASK, barrel_roll.TASK)}


def get_task(name: str) -> Task:
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(
            f"unknown task {name!r}; known tasks: {', '.join(sorted(TASKS))}"
        ) from None
