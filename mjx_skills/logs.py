"""Run logs: config.json, metrics.jsonl (one line per iteration), TensorBoard events and
the curriculum curve (curriculum.png). Notebooks and `plot` read the same files."""

from __future__ import annotations

import gzip
import json
import math
import pathlib
from concurrent.futures import ThreadPoolExecutor
from typing import Any

METRICS = "metrics.jsonl"
CONFIG = "config.json"
CURVE = "curriculum.png"


def _clean(v: Any) -> Any:
    """JSON-safe scalars: NaN/inf become null."""
    v = float(v) if hasattr(v, "__float__") and not isinstance(v, (bool, int)) else v
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def read_metrics(run_dir: pathlib.Path) -> list[dict]:
    """The run's rows; from metrics.jsonl.gz where only that is there (a run kept under
    benchmarks/results/ has its metrics gzipped)."""
    path = pathlib.Path(run_dir) / METRICS
    packed = path.with_name(METRICS + ".gz")
    if path.exists():
        text = path.read_text()
    elif packed.exists():
        text = gzip.decompress(packed.read_bytes()).decode()
    else:
        return []
    rows = []
    for line in text.splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:  # a line cut short by a crash
            continue
    return rows


class RunLog:
    """Appends iteration rows to metrics.jsonl and TensorBoard.

    metrics.jsonl is written and flushed at once, so a checkpoint never runs ahead of its
    log. TensorBoard's summaries are built on a background thread, in order, while the
    next iteration runs on the device: for the wall backflip's 43 columns they took ~6 ms
    of the training thread's time a row on a 2-core CPU, against ~0.1 s an iteration at
    128 envs on a GPU. A failure there is raised at the next row or at close.

    On resume, rows past the restored iteration (written after the last checkpoint) are
    dropped, so the log matches the state the run continues from.
    """

    def __init__(self, run_dir: pathlib.Path, keep_until: int | None = None):
        self.run_dir = pathlib.Path(run_dir)
        path = self.run_dir / METRICS
        if keep_until is not None and path.exists():
            rows = [r for r in read_metrics(self.run_dir) if r.get("iteration", 0) <= keep_until]
            tmp = path.with_suffix(".tmp")
            tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
            tmp.replace(path)
        self._file = path.open("a")
        self._tb = None
        self._error: Exception | None = None
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(str(self.run_dir / "tb"))
            self._worker = ThreadPoolExecutor(1, thread_name_prefix="tensorboard")
        except ImportError:  # TensorBoard events are optional
            pass

    def write(self, row: dict[str, Any]) -> None:
        self._raise_failure()
        row = {k: _clean(v) for k, v in row.items()}
        self._file.write(json.dumps(row) + "\n")
        self._file.flush()
        if self._tb is not None:
            self._worker.submit(self._add_scalars, row)

    def _add_scalars(self, row: dict[str, Any]) -> None:
        try:
            step = row.get("env_steps", 0)
            for k, v in row.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    self._tb.add_scalar(k, v, step)
        except Exception as e:  # noqa: BLE001 - raised in the training thread instead
            self._error = self._error or e

    def _raise_failure(self) -> None:
        """Raise, once, what failed on the background thread."""
        error, self._error = self._error, None
        if error is not None:
            raise error

    def close(self) -> None:
        """Finish the TensorBoard rows still queued, then close both files."""
        try:
            if self._tb is not None:
                self._worker.shutdown(wait=True)
                self._tb.close()
        finally:
            self._file.close()
        self._raise_failure()


def plot_curriculum(run_dir: pathlib.Path, quantity: str, unit: str) -> pathlib.Path:
    """Draw env steps against the curriculum value (and the success rate) to curriculum.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(run_dir)
    steps = [r["env_steps"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, [r["curriculum_value"] for r in rows], color="C0", label=quantity)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"{quantity} ({unit})")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    evals = [r for r in rows if r.get("eval/success_rate") is not None]
    ax2.plot(
        [r["env_steps"] for r in evals],
        [r["eval/success_rate"] for r in evals],
        color="C1",
        marker=".",
        label="eval success (current mu)",
    )
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_ylabel("success rate")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize=8)
    ax.set_title(pathlib.Path(run_dir).name)
    fig.tight_layout()
    out = pathlib.Path(run_dir) / CURVE
    fig.savefig(out)
    plt.close(fig)
    return out
