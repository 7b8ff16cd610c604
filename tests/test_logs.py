"""The run log's host work: TensorBoard rows built off the training thread, in order, the
curriculum's task-unit values computed once per mu, and the split of a run's wall time
(benchmarks/host_overhead.py)."""

from __future__ import annotations

import dataclasses
import struct
import threading

import pytest
from bench_scripts import benchmark_script

from mjx_skills import logs
from mjx_skills.tasks import get_task
from mjx_skills.train import curriculum_values


def _scalars(tb_dir) -> dict[str, list[tuple[int, float]]]:
    """Every scalar in a TensorBoard folder's event files, as (step, value) per tag, in file
    order (TFRecord: an 8-byte length, its 4-byte CRC, the event, the event's CRC)."""
    from tensorboardX.proto.event_pb2 import Event

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(tb_dir.glob("events.*")):
        data, at = path.read_bytes(), 0
        while at < len(data):
            (length,) = struct.unpack("<Q", data[at : at + 8])
            event = Event.FromString(data[at + 12 : at + 12 + length])
            at += 12 + length + 4
            for v in event.summary.value:
                out.setdefault(v.tag, []).append((event.step, v.simple_value))
    return out


def _row(i: int) -> dict:
    return {"iteration": i, "env_steps": 100 * i, "mu": 0.25 * i, "diverged": False}


def test_tensorboard_rows_are_built_off_the_training_thread_in_order(tmp_path):
    log = logs.RunLog(tmp_path)
    real, threads = log._tb.add_scalar, set()

    def add_scalar(*args):
        threads.add(threading.current_thread().name)
        real(*args)

    log._tb.add_scalar = add_scalar
    for i in range(1, 5):
        log.write(_row(i))
    log.close()  # waits for the queued rows
    assert threads and threading.current_thread().name not in threads
    scalars = _scalars(tmp_path / "tb")
    assert scalars["mu"] == [(100, 0.25), (200, 0.5), (300, 0.75), (400, 1.0)]
    assert scalars["iteration"] == [(100 * i, float(i)) for i in range(1, 5)]
    assert "diverged" not in scalars  # a flag is not a curve
    assert [r["iteration"] for r in logs.read_metrics(tmp_path)] == [1, 2, 3, 4]


def test_a_tensorboard_failure_is_raised_at_the_next_row_with_the_metrics_kept(tmp_path):
    log = logs.RunLog(tmp_path)

    def broken(*args):
        raise ValueError("no summary for you")

    log._tb.add_scalar = broken
    log.write(_row(1))
    log._worker.submit(lambda: None).result()  # the row queued before has been tried
    with pytest.raises(ValueError, match="no summary for you"):
        log.write(_row(2))
    log.close()  # raised once, where the training thread could see it
    assert [r["iteration"] for r in logs.read_metrics(tmp_path)] == [1]


def test_curriculum_values_are_the_tasks_in_its_units_computed_once_per_mu():
    spec = get_task("wall_backflip").curriculum
    calls: list[float] = []

    def wall(mu):
        calls.append(mu)
        return spec.value(mu)

    values = curriculum_values(dataclasses.replace(spec, value=wall))
    # the wall tilts from 45 deg to vertical over mu 0-0.5, then the help fades to 0 N
    assert values(0.25) == {"value": 67.5, "assist_force_N": 120.0, "termination_penalty": 2.0}
    assert values(0.75)["value"] == 90.0 and values(0.75)["assist_force_N"] == 60.0
    assert values(1.0)["assist_force_N"] == 0.0
    values(0.25)["value"] = -1.0  # a caller's copy: the remembered values stay
    assert values(0.25)["value"] == 67.5
    assert calls == [0.25, 0.75, 1.0]


def test_host_overhead_splits_a_runs_wall_time_from_its_rows():
    """Hand-built rows of 100 env steps: a 10 s compile, plain rows 120 ms apart around a
    100 ms step, a row after an evaluation 1.5 s on, and a 40 s fork."""
    split_wall = benchmark_script("host_overhead").split_wall
    rows, wall = [], 10.0
    for i in range(1, 12):
        wall += {1: 0.0, 5: 1.5, 9: 40.0}.get(i, 0.12)
        rows.append({"iteration": i, "env_steps": 100 * i, "wall_s": wall, "steps_per_s": 1000.0})
    rows[3]["eval/success_rate"] = 0.5  # iteration 4: the next row waited on it
    split = split_wall(rows)
    assert split["first_row_s"] == 10.0 and split["rows"] == 11
    assert split["plain_rows"] == 8 and split["rows_after_an_evaluation"] == 1
    assert split["ms_between_plain_rows"] == pytest.approx(120.0)
    assert split["ms_in_the_jitted_step"] == pytest.approx(100.0)
    assert split["ms_host_per_plain_row"] == pytest.approx(20.0)
    assert split["s_after_an_evaluation_median"] == 1.5
    assert split["gaps"] == [{"iteration": 9, "s": 40.0}]
