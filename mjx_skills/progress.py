"""Progress display for long runs: a rich bar on a terminal, plain lines elsewhere."""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.progress import BarColumn, TextColumn, TimeRemainingColumn
from rich.progress import Progress as RichProgress


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def describe(row: dict) -> str:
    """One status line: steps/s, mu, curriculum value, return, success, eval."""
    parts = [
        f"{_fmt(row.get('steps_per_s'), ',.0f')} steps/s",
        f"mu {row['mu']:.2f} ({row['curriculum_value']:.3g})",
        f"return {_fmt(row.get('episode_return'), '.2f')}",
        f"success {_fmt(row.get('success_rate'), '.0%')}",
    ]
    if row.get("eval/success_rate") is not None:
        parts.append(f"eval {row['eval/success_rate']:.0%}")
    if row.get("diverged"):
        parts.append(f"diverged {row['diverged']:.0f}")
    return "  ".join(parts)


def expected_end(row: dict) -> tuple[int, float]:
    """(the iteration the run will stop at, seconds until then): its last one, or an
    earlier one where its time limit (`time_left_s`) comes first, at the row's pace."""
    total, it = row["total_iterations"], row["iteration"]
    s_per_it = row["env_steps"] / max(it, 1) / max(row.get("steps_per_s") or 0.0, 1e-9)
    left = row.get("time_left_s")
    if left is not None:
        total = min(total, it + max(0, int(left / s_per_it)))
    return total, (total - it) * s_per_it


class Progress:
    """Use as a context manager; `update(row)` after each iteration."""

    def __init__(self, enabled: bool = True, every_s: float = 10.0):
        self.enabled = enabled
        self.console = Console(stderr=True)
        self.live = enabled and self.console.is_terminal
        self.every_s, self._last = every_s, 0.0
        self._bar = self._task = None

    def __enter__(self) -> Progress:
        if self.live:
            self._bar = RichProgress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total} it"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[status]}"),
                console=self.console,
            )
            self._bar.__enter__()
            self._task = self._bar.add_task("train", total=None, status="compiling...")
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)

    def say(self, text: str) -> None:
        console = self._bar.console if self._bar else self.console
        console.print(text, highlight=False, soft_wrap=True)

    def update(self, row: dict) -> None:
        if not self.enabled:
            return
        it = row["iteration"]
        total, eta = expected_end(row)
        if self._bar is not None:
            self._bar.update(self._task, completed=it, total=total, status=describe(row))
            return
        now = time.monotonic()
        if now - self._last >= self.every_s or it == total or "eval/return" in row:
            self._last = now
            print(
                f"[{it}/{total}] {row['env_steps']:,} steps  {describe(row)}  ETA {eta:.0f}s",
                file=sys.stderr,
                flush=True,
            )
