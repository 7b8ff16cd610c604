"""Summarise a training run the way skills_cpu_probes.json's entries read it: the
curriculum's advances, stretches of iterations (episode-weighted means of the episode
numbers, per-step means of the reward terms) and the training success at each curriculum
value, with how often episodes touched the obstacle where the task logs it and what a
touched and an untouched episode return. Prints JSON.

  python benchmarks/probe_summary.py RUN_DIR_OR_METRICS.jsonl.gz
"""

from __future__ import annotations

import argparse
import gzip
import json
import pathlib
import sys

from mjx_skills.logs import read_metrics


def load(path: pathlib.Path) -> list[dict]:
    """A run dir's metrics.jsonl, or a committed metrics.jsonl.gz."""
    if path.suffix == ".gz":
        with gzip.open(path, "rt") as f:
            return [json.loads(line) for line in f]
    return read_metrics(path)


def weighted(rows: list[dict], key: str, digits: int = 4) -> float | None:
    """Mean of `key` over the rows' episodes (rows with none count for nothing)."""
    pairs = [(r["episodes"], r[key]) for r in rows if r.get(key) is not None and r["episodes"]]
    total = sum(n for n, _ in pairs)
    return round(sum(n * v for n, v in pairs) / total, digits) if total else None


def advances(rows: list[dict]) -> list[list]:
    """[iteration, training minutes, curriculum value] at each change of mu."""
    out = []
    for prev, row in zip(rows, rows[1:], strict=False):
        if row["mu"] != prev["mu"]:
            out.append(
                [row["iteration"], round(row["wall_s"] / 60, 1), round(row["curriculum_value"], 3)]
            )
    return out


def keys(rows: list[dict], prefix: str) -> list[str]:
    """The metrics named `prefix...` in any row (an episode number's `_max` twin left out)."""
    found = {k for r in rows for k in r if k.startswith(prefix) and not k.endswith("_max")}
    return sorted(found)


def stretch(rows: list[dict], first: int, last: int) -> dict:
    sel = [r for r in rows if first <= r["iteration"] <= last]
    terms = keys(sel, "reward/")
    return {
        "iterations": f"{first}-{last}",
        "episode_return": weighted(sel, "episode_return"),
        "training_success": weighted(sel, "success_rate"),
        **{k: weighted(sel, k) for k in keys(sel, "episode/")},
        "reward_per_step": {
            k.removeprefix("reward/"): round(sum(r[k] for r in sel) / len(sel), 4) for k in terms
        },
        "max_pre_tanh_loc": round(max(r["loss/policy_dist_max_loc"] for r in sel), 2),
    }


def at_each_value(rows: list[dict]) -> list[dict]:
    """Per curriculum value (task units): its iterations and training success, and for an
    obstacle task how often training episodes and the evaluated mode touched it (and, where
    logged, training episodes by the part of the robot that touched)."""
    out = []
    for value in sorted({round(r["curriculum_value"], 3) for r in rows}):
        sel = [r for r in rows if round(r["curriculum_value"], 3) == value]
        entry = {"curriculum_value": value, "iterations": len(sel)}
        if any("episode/touched_obstacle" in r for r in sel):
            evals = [r["eval/touched_obstacle"] for r in sel if "eval/touched_obstacle" in r]
            entry["training_touched"] = weighted(sel, "episode/touched_obstacle", 3)
            entry["eval_mode_touched_range"] = [min(evals), max(evals)] if evals else None
            for k in keys(sel, "episode/touched_by_"):  # which part touched (running jump)
                entry["training_" + k.removeprefix("episode/")] = weighted(sel, k, 3)
        entry["training_success"] = weighted(sel, "success_rate", 3)
        out.append(entry)
    return out


def return_against_touched(rows: list[dict]) -> dict | None:
    """The episode return an untouched and a touched episode earn, from a least-squares
    line of each iteration's mean return on its touched share, over the iterations with
    the obstacle above the floor (None for a task that logs no touches, or too few)."""
    pts = [
        (r["episode/touched_obstacle"], r["episode_return"])
        for r in rows
        if r["curriculum_value"] > 0
        and r["episodes"]
        and r.get("episode/touched_obstacle") is not None
    ]
    if len(pts) < 2:
        return None
    mean_t = sum(t for t, _ in pts) / len(pts)
    mean_r = sum(v for _, v in pts) / len(pts)
    spread = sum((t - mean_t) ** 2 for t, _ in pts)
    if spread == 0:
        return None
    slope = sum((t - mean_t) * (v - mean_r) for t, v in pts) / spread
    untouched = mean_r - slope * mean_t
    return {
        "iterations": len(pts),
        "untouched": round(untouched, 2),
        "touched": round(untouched + slope, 2),
    }


def summary(rows: list[dict]) -> dict:
    last = rows[-1]["iteration"]
    spans = [(a, b) for a, b in ((1001, 1100), (1901, 2000), (last - 99, last)) if b <= last]
    return {
        "iterations": f"1-{last}",
        "minutes": round(rows[-1]["wall_s"] / 60, 1),
        "advances": advances(rows),
        "stretches": [stretch(rows, a, b) for a, b in spans],
        "at_each_value": at_each_value(rows),
        "return_against_touched": return_against_touched(rows),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", type=pathlib.Path, help="run dir or metrics.jsonl.gz")
    path = parser.parse_args().metrics
    try:
        rows = load(path) if path.exists() else []
    except (OSError, EOFError, json.JSONDecodeError) as err:  # a cut or corrupt .gz
        rows, why = [], f"cannot read {path}: {err}"
    else:
        why = f"no metrics rows in {path}"
    if not rows:
        print(f"probe_summary.py: {why}", file=sys.stderr)
        raise SystemExit(2)
    print(json.dumps(summary(rows), indent=1))


if __name__ == "__main__":
    main()
