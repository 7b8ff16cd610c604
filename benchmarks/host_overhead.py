"""Where a training run's wall time goes beyond its jitted iterations, from its metrics,
and what the loop's host work costs on this machine.

    python benchmarks/host_overhead.py RUN_DIR_OR_METRICS_FILE... [--upto N] [--out FILE.json]
    python benchmarks/host_overhead.py --host [--out FILE.json]
    python benchmarks/host_overhead.py --train TASK [--envs 16] [--unroll 8] [--iterations 300]
                                       [--checkpoint-every 25] [--out FILE.json]

From a run's metrics.jsonl (or .gz; a run dir or the file): its first iteration (the
compile), the mean wall time between plain rows against the jitted step with its metrics'
transfer (each row's `steps_per_s`), the rows after an evaluation (the evaluation, a
checkpoint and the curve), and gaps over GAP_S (a staged run's forks, a resume). At 128
envs on an H200 the wall backflip spent 115.6 ms a row, 95.5 of it in the step.

`--host` times, here, the loop's host work per row: metrics.jsonl and TensorBoard
(`RunLog.write`, which builds the summaries on its worker) against the summaries built on
the training thread as before, each task's `curriculum_row` with its values remembered
per mu against computed afresh, and one curriculum.png. `--train` trains a small run of
the flip preset here, without evaluations, and splits its rows: run it at two commits for
a before and after on one machine.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import tempfile
import time

from mjx_skills import logs

GAP_S = 5.0  # a row this long after the one before is no iteration (a fork, a resume)


def split_wall(rows: list[dict]) -> dict:
    """The wall time of a run's rows, split: the first row (compile), plain rows against
    their jitted step (`env_steps / iteration` over `steps_per_s`), rows after an
    evaluation, and gaps over GAP_S."""
    batch = rows[0]["env_steps"] / rows[0]["iteration"]
    plain, step, after_eval, gaps = [], [], [], []
    for before, row in zip(rows, rows[1:], strict=False):
        dt = row["wall_s"] - before["wall_s"]
        if dt > GAP_S:
            gaps.append({"iteration": row["iteration"], "s": round(dt, 2)})
        elif "eval/success_rate" in before:
            after_eval.append(dt)
        else:
            plain.append(dt)
            step.append(batch / row["steps_per_s"])
    mean_ms = lambda xs: round(1000 * statistics.fmean(xs), 2) if xs else None  # noqa: E731
    return {
        "rows": len(rows),
        "first_row_s": round(rows[0]["wall_s"], 2),
        "wall_s": round(rows[-1]["wall_s"], 2),
        "plain_rows": len(plain),
        "ms_between_plain_rows": mean_ms(plain),
        "ms_in_the_jitted_step": mean_ms(step),
        "ms_host_per_plain_row": (round(mean_ms(plain) - mean_ms(step), 2) if plain else None),
        "rows_after_an_evaluation": len(after_eval),
        "s_after_an_evaluation_median": (
            round(statistics.median(after_eval), 3) if after_eval else None
        ),
        "s_after_evaluations": round(sum(after_eval), 1),
        "gaps": gaps,
    }


def metrics_of(path: pathlib.Path) -> list[dict]:
    """A run dir's rows, or a metrics file's."""
    if path.is_dir():
        return logs.read_metrics(path)
    with tempfile.TemporaryDirectory() as tmp:  # read_metrics reads a run dir's file
        name = logs.METRICS + (".gz" if path.suffix == ".gz" else "")
        (pathlib.Path(tmp) / name).write_bytes(path.read_bytes())
        return logs.read_metrics(pathlib.Path(tmp))


def _per_call_ms(fn, reps: int) -> float:
    fn()  # warm
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return round(1000 * (time.perf_counter() - t) / reps, 3)


def _row_costs(spec, state, reps: int) -> dict[str, float]:
    from mjx_skills.train import curriculum_row, curriculum_values

    values = curriculum_values(spec)
    return {
        "remembered": _per_call_ms(lambda: curriculum_row(spec, state, values=values), reps),
        "afresh": _per_call_ms(lambda: curriculum_row(spec, state), reps),
    }


def host_costs(reps: int = 200) -> dict:
    """This machine's cost of the loop's host work, per row, in ms (a curve: per draw)."""
    import numpy as np

    from mjx_skills.curricula import threshold
    from mjx_skills.tasks import TASKS

    row = {f"reward/term_{i}": 0.1 * i for i in range(20)} | {
        f"loss/term_{i}": 0.01 * i for i in range(20)
    }
    row |= {"iteration": 1, "env_steps": 4096, "wall_s": 1.0, "mu": 0.5, "curriculum_value": 1.0}
    out: dict = {"columns": len(row)}
    with tempfile.TemporaryDirectory() as tmp:
        log = logs.RunLog(pathlib.Path(tmp))
        out["runlog_write_ms"] = _per_call_ms(lambda: log.write(row), reps)
        log._worker.submit(lambda: None).result()
        out["summaries_on_the_training_thread_ms"] = _per_call_ms(
            lambda: log._add_scalars(row), reps
        )
        log.close()
        rows = [row | {"iteration": i, "env_steps": 4096 * i} for i in range(1, 3001)]
        (pathlib.Path(tmp) / logs.METRICS).write_text("".join(json.dumps(r) + "\n" for r in rows))
        t = time.perf_counter()
        logs.plot_curriculum(pathlib.Path(tmp), "value", "unit")
        out["curve_of_3000_rows_s"] = round(time.perf_counter() - t, 3)
    state = threshold.CurriculumState(
        mu=np.float32(0.5),
        step=np.float32(0.02),
        threshold=np.float32(5.0),
        advances=np.int32(3),
        last_mean_return=np.float32(2.0),
        last_episodes=np.float32(100.0),
    )
    out["curriculum_row_ms"] = {
        name: _row_costs(task.curriculum, state, reps) for name, task in TASKS.items()
    }
    return out


def train_and_split(task: str, envs: int, unroll: int, iterations: int, checkpoint_every: int):
    """A small run of the flip preset here, without evaluations, and its split."""
    from mjx_skills.config import PRESETS, override
    from mjx_skills.train import train

    fields = {"ppo.num_envs": envs, "ppo.unroll_length": unroll}
    cfg = override(
        PRESETS["flip"], task=task, eval_every=0, checkpoint_every=checkpoint_every, **fields
    )
    cfg = override(cfg, total_steps=iterations * cfg.ppo.env_steps_per_iteration)
    with tempfile.TemporaryDirectory() as tmp:
        train(cfg, pathlib.Path(tmp) / "run", say=lambda s: None)
        split = split_wall(logs.read_metrics(pathlib.Path(tmp) / "run"))
    return {"task": task, "num_envs": envs, "unroll_length": unroll} | split


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="*", type=pathlib.Path)
    p.add_argument("--host", action="store_true", help="time the loop's host work here")
    p.add_argument("--train", metavar="TASK", help="train a small run here and split it")
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--unroll", type=int, default=8)
    p.add_argument("--iterations", type=int, default=300)
    p.add_argument("--checkpoint-every", type=int, default=25)
    p.add_argument("--upto", type=int, help="only the rows to this iteration (one device's part)")
    p.add_argument("--out", type=pathlib.Path)
    a = p.parse_args()
    if not (a.runs or a.host or a.train):
        p.error("name a run dir or metrics file, --host or --train TASK")
    upto = a.upto or float("inf")
    result: dict = {
        str(r): split_wall([row for row in metrics_of(r) if row["iteration"] <= upto])
        for r in a.runs
    }
    if a.train:
        result["train"] = train_and_split(
            a.train, a.envs, a.unroll, a.iterations, a.checkpoint_every
        )
    if a.host:
        import os
        import platform

        machine = f"{os.cpu_count()} CPU cores, {platform.machine()}"
        result["host"] = host_costs() | {"machine": machine}
    text = json.dumps(result, indent=2)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
