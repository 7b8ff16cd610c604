"""Summarise an obstacle task's training run the way skills_cpu_probes.json's entries read
it: the curriculum's advances, episode-weighted stretches, and how often episodes touched
the obstacle at each height. Prints JSON.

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


def stretch(rows: list[dict], first: int, last: int) -> dict:
    sel = [r for r in rows if first <= r["iteration"] <= last]
    return {
        "iterations": f"{first}-{last}",
        "episode_return": weighted(sel, "episode_return"),
        "training_success": weighted(sel, "success_rate"),
        "forward_velocity_reward_per_step": round(
            sum(r["reward/forward_velocity"] for r in sel) / len(sel), 4
        ),
        "max_pre_tanh_loc": round(max(r["loss/policy_dist_max_loc"] for r in sel), 2),
    }


def touched_at_each_height(rows: list[dict]) -> list[dict]:
    out = []
    for height in sorted({round(r["curriculum_value"], 3) for r in rows}):
        sel = [r for r in rows if round(r["curriculum_value"], 3) == height]
        evals = [r["eval/touched_obstacle"] for r in sel if "eval/touched_obstacle" in r]
        out.append(
            {
                "height_m": height,
                "iterations": len(sel),
                "training_touched": weighted(sel, "episode/touched_obstacle", 3),
                "eval_mode_touched_range": [min(evals), max(evals)] if evals else None,
                "training_success": weighted(sel, "success_rate", 3),
            }
        )
    return out


def summary(rows: list[dict]) -> dict:
    last = rows[-1]["iteration"]
    spans = [(a, b) for a, b in ((1001, 1100), (1901, 2000), (last - 99, last)) if b <= last]
    return {
        "iterations": f"1-{last}",
        "minutes": round(rows[-1]["wall_s"] / 60, 1),
        "advances": advances(rows),
        "stretches": [stretch(rows, a, b) for a, b in spans],
        "touched_at_each_height": touched_at_each_height(rows),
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
