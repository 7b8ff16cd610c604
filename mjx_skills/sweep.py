"""A grid of training runs with one budget: observation variant x network x seed.

The sweep dir holds one run dir per cell and `sweep.json`, the index `plot` and the
notebooks read. Running the same sweep again continues it: finished runs are skipped,
interrupted ones resumed from their last checkpoint.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import pathlib
import shutil
from collections.abc import Callable

from mjx_skills import checkpoint
from mjx_skills.config import TrainConfig, override
from mjx_skills.plots import SWEEP_INDEX, label
from mjx_skills.train import prepare_dir, train


@dataclasses.dataclass(frozen=True)
class Cell:
    obs: str
    network: str
    seed: int

    def run_dir(self) -> str:
        tag = label({"env": {"obs": self.obs}, "ppo": {"network": self.network}})
        return f"{tag}-seed{self.seed}"


def cells(obs: list[str], networks: list[str], seeds: int, first_seed: int = 0) -> list[Cell]:
    """The grid's cells, seeds first_seed .. first_seed + seeds - 1 of each variant: a
    study split over several machines or jobs gives each its own seeds."""
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    if first_seed < 0:
        raise ValueError(f"first_seed must be >= 0, got {first_seed}")
    if not obs or not networks:
        raise ValueError("a sweep needs at least one --obs and one --net value")
    grid = itertools.product(
        dict.fromkeys(obs), dict.fromkeys(networks), range(first_seed, first_seed + seeds)
    )
    return [Cell(o, n, s) for o, n, s in grid]


def _write_index(sweep_dir: pathlib.Path, base: TrainConfig, grid: list[Cell], done: set) -> None:
    index = {
        "task": base.task,
        "total_steps": base.total_steps,
        "runs": [
            dataclasses.asdict(c) | {"run_dir": c.run_dir(), "finished": c.run_dir() in done}
            for c in grid
        ],
    }
    tmp = sweep_dir / (SWEEP_INDEX + ".tmp")
    tmp.write_text(json.dumps(index, indent=2) + "\n")
    tmp.replace(sweep_dir / SWEEP_INDEX)


def run_sweep(
    base: TrainConfig,
    sweep_dir: pathlib.Path,
    grid: list[Cell],
    say: Callable[[str], None] = print,
    **train_kwargs,
) -> list[dict]:
    """Train every cell of `grid` (validated up front) into `sweep_dir`; last rows. A cell's
    base.max_minutes counts from the end of its first iteration, so the cell that compiles
    into a cold cache (warp's kernels, XLA's) is not the one cut short."""
    configs = {
        c: override(base, **{"env.obs": c.obs, "ppo.network": c.network, "seed": c.seed})
        for c in grid
    }
    for config in configs.values():
        config.validate()
    prepare_dir(sweep_dir)
    done: set[str] = set()
    _write_index(sweep_dir, base, grid, done)
    rows = []
    for i, (cell, config) in enumerate(configs.items(), 1):
        run_dir = sweep_dir / cell.run_dir()
        saved = checkpoint.steps(run_dir)
        if saved and saved[-1] >= config.iterations:
            say(f"[{i}/{len(grid)}] {cell.run_dir()}: finished earlier")
            rows.append({})
        else:
            say(f"[{i}/{len(grid)}] {cell.run_dir()}")
            if not saved and run_dir.exists():  # crashed before its first checkpoint
                shutil.rmtree(run_dir)
            resume = bool(saved)
            rows.append(
                train(config, run_dir, resume, say=say, time_after_compile=True, **train_kwargs)
            )
        done.add(cell.run_dir())
        _write_index(sweep_dir, base, grid, done)
    return rows
