"""The README's performance table, from a throughput.json that throughput.py --grid wrote
(and peer.py extended): one Markdown row per measured (task, impl, size), so the table is
the file's numbers and nothing else.

    python benchmarks/perf_table.py benchmarks/results/throughput.json

Rows: the SGD phase's GAE unroll (ppo.gae_unroll; a row measured before that field
existed ran brax's scan, 1), training env and physics steps/s beside the raw ceiling of
the same scene and size (ratio: the issue's target is >= 0.5), compile time to the first
finished iteration and peak device memory per env; raw-only rows (a scene without a
training measurement) show the ceiling alone; a configuration that failed (e.g. out of
memory) shows its error. Then one line on the peer (MuJoCo Playground's Go1 joystick, same
job) where peer.py added it.
"""

from __future__ import annotations

import json
import pathlib
import sys
from typing import NoReturn

COLUMNS = (
    "task (scene)",
    "impl",
    "envs",
    "GAE unroll",
    "train env steps/s",
    "train physics steps/s",
    "raw physics steps/s",
    "ratio",
    "compile s",
    "peak kB/env",
)


def millions(x: float | None) -> str:
    return "-" if x is None else f"{x / 1e6:.2f} M"


def table_row(r: dict) -> str:
    """One row of the table; a missing field (raw-only, failed) is `-`."""
    scene = r.get("scene", "").removesuffix(".xml").removeprefix("scene_")
    task = f"{r['task']} ({scene})" if scene else r["task"]
    if "error" in r:
        cells = [task, r["impl"], str(r["num_envs"]), f"failed: {r['error']}", *["-"] * 6]
        return "| " + " | ".join(cells) + " |"
    mem = r.get("peak_mem_bytes_per_env")
    trained = r.get("train_env_steps_per_s") is not None
    cells = [
        task,
        r["impl"],
        str(r["num_envs"]),
        str(r.get("gae_unroll", 1)) if trained else "-",  # rows before the field: brax's scan
        millions(r.get("train_env_steps_per_s")),
        millions(r.get("train_physics_steps_per_s")),
        millions(r.get("raw_physics_steps_per_s")),
        "-" if r.get("ratio") is None else f"{r['ratio']:.2f}",
        "-" if r.get("compile_s") is None else f"{r['compile_s']:.1f}",
        "-" if mem is None else f"{mem / 1e3:.0f}",
    ]
    return "| " + " | ".join(cells) + " |"


def table(result: dict) -> str:
    """The whole table, its rows sorted by task, impl and size, then the peer's line."""
    rows = sorted(result["rows"], key=lambda r: (r["task"], r["impl"], r["num_envs"]))
    lines = [
        f"{result['device']}, `{result['command']}` ({result['date']}):",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + " --- |" * len(COLUMNS),
        *map(table_row, rows),
    ]
    if "sources" in result:  # merged from several calls (merge_throughput.py)
        files = ", ".join(f"`{name}`" for name in result["sources"])
        lines += ["", f"Rows from {files} (each row's `source`)."]
    if "peer_playground_physics_steps_per_s" in result:
        lines += [
            "",
            f"Peer, same job: MuJoCo Playground's {result['peer_playground_env']} at "
            f"{result['peer_num_envs']} envs trains at "
            f"{millions(result['peer_playground_physics_steps_per_s'])} physics steps/s; "
            f"ours ({result['task']}, {result['num_envs']} envs) "
            f"{millions(result['train_physics_steps_per_s'])}, "
            f"**{result['speedup_vs_peer']:.2f}x** (target >= 1.5).",
        ]
    return "\n".join(lines)


def fail(message: str) -> NoReturn:
    print(f"perf_table.py: {message}", file=sys.stderr)
    sys.exit(2)


def main() -> None:
    if len(sys.argv) != 2:
        fail("usage: python benchmarks/perf_table.py THROUGHPUT_JSON")
    path = pathlib.Path(sys.argv[1])
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")
    if not isinstance(result, dict) or not result.get("rows"):
        fail(f"{path}: no grid rows (run throughput.py --grid)")
    print(table(result))


if __name__ == "__main__":
    main()
