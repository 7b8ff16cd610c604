"""Curriculum curves across runs: the paper's Fig. 7 for any task.

Reads the run dirs `train` writes (`config.json`, `metrics.jsonl`) or a sweep dir (its
`sweep.json` lists the runs), groups runs that differ only by seed, and draws one line
per group (the mean, with the min-max band over seeds), labelled like the paper:
fo/ro (full/reduced observation) and sn/ln (small/large network), plus any other setting
that tells two groups apart.
"""

from __future__ import annotations

import json
import pathlib
from collections import defaultdict

import numpy as np

from mjx_skills.config import SAVED_BEFORE, TrainConfig, flatten
from mjx_skills.logs import CONFIG, METRICS, read_metrics
from mjx_skills.tasks import get_task

SWEEP_INDEX = "sweep.json"
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg")
X_AXES = {"env_steps": "environment steps", "wall_s": "wall-clock seconds"}
Y_AXES = ("curriculum", "return", "success")


def run_dirs(paths: list[pathlib.Path]) -> list[pathlib.Path]:
    """Expand sweep dirs into their runs; keep run dirs; reject anything else."""
    out = []
    for p in map(pathlib.Path, paths):
        if (p / SWEEP_INDEX).is_file():
            index = json.loads((p / SWEEP_INDEX).read_text())
            # cells a sweep in progress has not started yet have no config.json
            out += [
                p / r["run_dir"] for r in index["runs"] if (p / r["run_dir"] / CONFIG).is_file()
            ]
        elif (p / CONFIG).is_file():
            out.append(p)
        else:
            raise FileNotFoundError(f"{p} is neither a run dir (no {CONFIG}) nor a sweep dir")
    return out


def label(config: dict) -> str:
    """fo-sn, ro-ln, ... (custom networks keep their sizes)."""
    obs = {"full": "fo", "reduced": "ro"}[config["env"]["obs"]]
    net = {"small": "sn", "large": "ln"}.get(config["ppo"]["network"], config["ppo"]["network"])
    return f"{obs}-{net}"


def group_labels(configs: list[dict]) -> list[str]:
    """One label per config: runs that differ only by seed share it; runs that differ in
    more get the paper's label plus the settings that tell them apart. A field a config
    lacks (saved before it existed) reads as `TrainConfig.from_dict` reads it."""
    defaults = flatten(TrainConfig().to_dict() | SAVED_BEFORE)
    flat = [{k: v for k, v in (defaults | flatten(c)).items() if k != "seed"} for c in configs]
    base = [label(c) for c in configs]
    labels = []
    for i, f in enumerate(flat):
        rivals = [g for j, g in enumerate(flat) if base[j] == base[i] and g != f]
        differing = sorted({k for g in rivals for k in f if g.get(k) != f[k]})
        extra = " ".join(f"{k.rpartition('.')[2]}={f[k]}" for k in differing)
        labels.append(f"{base[i]} {extra}" if extra else base[i])
    return labels


# named y axes besides "curriculum": (metrics.jsonl key, axis label)
NAMED_Y = {
    "return": ("episode_return", "mean episode return"),
    "success": ("eval/success_rate", "eval success rate"),
}


def y_value(row: dict, y: str, value_of) -> float | None:
    """The y of a metrics row: a named axis, or any metrics.jsonl key (`loss/v_loss`)."""
    if y == "curriculum":
        return value_of(row["mu"])
    return row.get(NAMED_Y[y][0] if y in NAMED_Y else y)


def _task(config: dict):
    """The task of a saved run config, with its options (they set the curriculum values)."""
    return get_task(config["task"], dict(config.get("task_options", ())))


def curves(dirs: list[pathlib.Path], x: str = "env_steps", y: str = "curriculum") -> dict:
    """{label: (x grid, mean, min, max, n_seeds)}; runs of one label share a grid."""
    if x not in X_AXES:
        raise ValueError(f"x must be one of {sorted(X_AXES)}, got {x!r}")
    groups: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    configs = [json.loads((d / CONFIG).read_text()) for d in dirs]
    for d, config, name in zip(dirs, configs, group_labels(configs), strict=True):
        spec = _task(config).curriculum
        rows = [r for r in read_metrics(d) if y_value(r, y, spec.value) is not None]
        if not rows:
            continue
        xs = np.array([r[x] for r in rows], float)
        ys = np.array([float(y_value(r, y, spec.value)) for r in rows], float)
        groups[name].append((xs, ys))
    if not groups and y not in Y_AXES:
        raise ValueError(
            f"no metric {y!r} in {', '.join(map(str, dirs))}: y is one of {Y_AXES} "
            "or a key of metrics.jsonl (e.g. loss/v_loss, episode/max_rotation)"
        )
    out = {}
    for name, runs in groups.items():
        grid = np.linspace(max(xs[0] for xs, _ in runs), min(xs[-1] for xs, _ in runs), 200)
        stack = np.stack([np.interp(grid, xs, ys) for xs, ys in runs])
        out[name] = (grid, stack.mean(0), stack.min(0), stack.max(0), len(runs))
    return out


FRACTIONS = (0.25, 0.5, 1.0)  # of the curriculum (mu): the paper's Fig. 7 milestones


def steps_to(rows: list[dict], fraction: float) -> int | None:
    """env_steps of the first metrics row whose mu reached `fraction` (None: never)."""
    for r in rows:
        if r.get("mu") is not None and r["mu"] >= fraction - 1e-6:
            return int(r["env_steps"])
    return None


def run_key(run_dir: pathlib.Path) -> str:
    """A run's name in a table: its sweep (or parent) folder and its own, `fo/fo-sn-seed0`."""
    return f"{run_dir.parent.name}/{run_dir.name}"


def steps_to_table(dirs: list[pathlib.Path], fractions=FRACTIONS) -> dict[str, dict]:
    """Per label (runs that differ only by seed): each run's env steps to reach each
    fraction of the curriculum, and the mean over the runs that got there with how many
    did (mean_over_reached)."""
    keys = {f: f"{f:g}" for f in fractions}  # JSON keys: "0.25", "0.5", "1"
    configs = [json.loads((d / CONFIG).read_text()) for d in dirs]
    groups: dict[str, dict] = defaultdict(lambda: {"runs": {}})
    for d, config, name in zip(dirs, configs, group_labels(configs), strict=True):
        rows = read_metrics(d)
        groups[name]["runs"][run_key(d)] = {
            "seed": config["seed"],
            "final_mu": rows[-1]["mu"] if rows else None,
            "env_steps": rows[-1]["env_steps"] if rows else 0,
            "steps_to": {k: steps_to(rows, f) for f, k in keys.items()},
        }
    for group in groups.values():
        runs = list(group["runs"].values())
        group["mean_steps_to"], group["reached"] = {}, {}
        for k in keys.values():
            steps = [r["steps_to"][k] for r in runs]
            group["mean_steps_to"][k], group["reached"][k] = mean_over_reached(steps)
    return dict(sorted(groups.items()))


def mean_over_reached(steps: list[int | None]) -> tuple[int | None, str]:
    """The mean env steps of the runs that got there (None: none did) and how many did
    ("1/2"), side by side: a mean over the lucky seeds alone would flatter a variant."""
    hit = [s for s in steps if s is not None]
    return (round(sum(hit) / len(hit)) if hit else None), f"{len(hit)}/{len(steps)}"


def y_label(dirs: list[pathlib.Path], y: str) -> str:
    if y != "curriculum":
        return NAMED_Y[y][1] if y in NAMED_Y else y
    tasks = [_task(json.loads((d / CONFIG).read_text())) for d in dirs]
    specs = {(t.curriculum.quantity, t.curriculum.unit) for t in tasks}
    return "; ".join(f"{q} ({u})" for q, u in sorted(specs))


def plot(
    paths: list[pathlib.Path],
    out: pathlib.Path,
    x: str = "env_steps",
    y: str = "curriculum",
    log_y: bool = False,
) -> int:
    """Draw the curves of `paths` to `out` (PNG). Returns the number of lines drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = pathlib.Path(out)
    if out.suffix.lower() not in IMAGE_SUFFIXES:
        raise ValueError(f"{out}: expected a {' or '.join(IMAGE_SUFFIXES)} file")
    dirs = run_dirs(paths)
    data = curves(dirs, x, y)
    if not data:
        raise ValueError(f"no {METRICS} rows to plot in {', '.join(map(str, paths))}")
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for i, (name, (grid, mean, lo, hi, n)) in enumerate(sorted(data.items())):
        ax.plot(grid, mean, color=f"C{i}", label=f"{name} ({n} seed{'s' * (n > 1)})")
        if n > 1:
            ax.fill_between(grid, lo, hi, color=f"C{i}", alpha=0.2, linewidth=0)
    ax.set_xlabel(X_AXES[x])
    ax.set_ylabel(y_label(dirs, y))
    if log_y:
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return len(data)
