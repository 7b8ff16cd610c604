"""One throughput.json for one card, from the measurement files of several device calls.

    python benchmarks/merge_throughput.py HEADLINE_JSON [GRID_JSON...] --out THROUGHPUT_JSON

A whole grid (every scene, impl and size, then Playground's peer) is longer than one device
call, so it was measured in parts. This keeps HEADLINE_JSON's fields (the spine's: task,
envs, train and raw physics steps/s, ratio, compile; and the peer's, measured in its call)
and gathers every file's rows (`rows`, `raw_rows`, and a file's own headline where it
trained) into `rows`, each naming the file and date it came from. Where two files measured
the same (task, impl, envs), the later on the command line wins, HEADLINE_JSON last; a raw-only
row gives way to a trained row of the same key, which holds the raw ceiling too. All files
must name the same device: a table of mixed cards would compare nothing. Bad input gets one
line and exit 2. `python benchmarks/perf_table.py THROUGHPUT_JSON` prints the result.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from typing import NoReturn

ROW_FIELDS = (
    "task",
    "scene",
    "impl",
    "num_envs",
    "unroll_length",
    "num_minibatches",
    "num_epochs",
    "gae_unroll",
    "network",
    "substeps",
    "train_env_steps_per_s",
    "train_physics_steps_per_s",
    "raw_physics_steps_per_s",
    "ratio",
    "compile_s",
    "peak_mem_bytes_per_env",
    "constraint_rows_per_world",
)


def fail(message: str) -> NoReturn:
    print(f"merge_throughput.py: {message}", file=sys.stderr)
    sys.exit(2)


def load(path: pathlib.Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")
    if not isinstance(data, dict) or "device" not in data:
        fail(f"{path}: not a throughput result (no 'device')")
    return data


def file_rows(data: dict, source: str) -> list[dict]:
    """A file's measured rows, its headline among them where it trained, each tagged with
    where it came from."""
    headline = data.get("headline", data)
    rows = [*data.get("rows", []), *data.get("raw_rows", [])]
    if "train_env_steps_per_s" in headline:
        rows.append({k: headline[k] for k in ROW_FIELDS if k in headline})
    date = data.get("date")
    return [{"impl": "jax"} | r | {"source": source, "date": r.get("date", date)} for r in rows]


def key(row: dict) -> tuple[str, str, int]:
    return row["task"], row["impl"], row["num_envs"]


def merge_rows(rows: list[dict]) -> list[dict]:
    """One row per (task, impl, envs): the last measured, a trained one over a raw-only one."""
    merged: dict[tuple, dict] = {}
    for row in rows:
        old = merged.get(key(row))
        trained = "train_env_steps_per_s" in row or "error" in row
        if old is not None and "train_env_steps_per_s" in old and not trained:
            continue
        merged[key(row)] = row
    return sorted(merged.values(), key=lambda r: (r["task"], r["impl"], r["num_envs"]))


def merge(headline: dict, grids: list[tuple[str, dict]], headline_source: str) -> dict:
    devices = {headline["device"], *(data["device"] for _, data in grids)}
    if len(devices) > 1:
        fail(f"the files name different devices: {', '.join(sorted(devices))}")
    files = [*grids, (headline_source, headline)]  # the headline's file last: it wins
    rows = [r for source, data in files for r in file_rows(data, source)]
    return headline | {"rows": merge_rows(rows), "sources": [source for source, _ in files]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("headline", type=pathlib.Path)
    p.add_argument("grids", type=pathlib.Path, nargs="*")
    p.add_argument("--out", type=pathlib.Path, required=True)
    args = p.parse_args()
    headline = load(args.headline)
    if "train_env_steps_per_s" not in headline:
        fail(f"{args.headline}: no headline training row ('train_env_steps_per_s')")
    grids = [(path.name, load(path)) for path in args.grids]
    result = merge(headline, grids, args.headline.name)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}: {len(result['rows'])} rows from {len(result['sources'])} files")


if __name__ == "__main__":
    main()
