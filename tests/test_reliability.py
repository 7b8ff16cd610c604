"""Reliability: crashes, signals, damaged checkpoints, bad input, numerical faults, disk faults.

Every training here uses `PRESETS["tiny"]` with only total_steps / seed / eval_every /
checkpoint_every changed, so the whole pytest process (and, through the persistent
compile cache, every `python -m mjx_skills.cli` subprocess) shares one compiled iteration.

A test that finds a bug is marked `xfail(strict=True)` with the file and the fix; all the
bugs these tests found (at 0d50bee) are fixed as of fbe1f9c, so none is marked now.
"""

from __future__ import annotations

import contextlib
import errno
import importlib.util
import json
import math
import os
import pathlib
import random
import re
import shutil
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

import mjx_skills.render as render_mod
import mjx_skills.sweep as sweep_mod
import mjx_skills.train as train_mod
from mjx_skills import checkpoint, logs, ppo
from mjx_skills.cli import main
from mjx_skills.config import PRESETS, override
from mjx_skills.train import Run, train

TINY = PRESETS["tiny"]
B = TINY.ppo.env_steps_per_iteration  # env steps per iteration (256)
HUGE = str(10**30)
HAS_WARP = importlib.util.find_spec("mujoco_warp") is not None  # else --impl warp is refused
TIMING_KEYS = {"wall_s", "steps_per_s", "compile_s"}

pytestmark = pytest.mark.slow


# --- helpers ---------------------------------------------------------------------------


def _quiet(_text: str) -> None:
    pass


def _iterations(run_dir: pathlib.Path) -> list[int]:
    return [r["iteration"] for r in logs.read_metrics(run_dir)]


def _last_iteration(run_dir: pathlib.Path) -> int:
    return max(_iterations(run_dir), default=0)


def _tmp_entries(run_dir: pathlib.Path, since: int = 0) -> list[str]:
    """Orbax temp folders (half-written checkpoints) in `run_dir`, of steps >= `since`."""
    root = run_dir / checkpoint.CHECKPOINT_DIR
    names = [p.name for p in root.iterdir() if "tmp" in p.name] if root.is_dir() else []
    return sorted(n for n in names if int(re.match(r"\d*", n).group() or 0) >= since)


def _snapshot(root: pathlib.Path) -> dict[str, tuple]:
    """Every file and folder under `root`: kind, size, mtime (ns)."""
    out = {}
    for p in sorted(root.rglob("*")):
        s = p.lstat()
        out[str(p.relative_to(root))] = (p.is_dir(), s.st_size if p.is_file() else 0, s.st_mtime_ns)
    return out


def _dirs(root: pathlib.Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_dir()}


def _one_error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{err}"
    assert lines[0].startswith("mjx-skills: error:"), lines[0]
    return lines[0]


def _to_host(tree):
    """Fresh host copies of every leaf. (brax's UInt64 normaliser count turns its halves
    back into device arrays on construction: never hand one copy to two donating calls.)"""
    return jax.tree.map(np.array, jax.device_get(tree))


def _host_leaves(tree) -> list[tuple[str, np.ndarray]]:
    flat, _ = jax.tree_util.tree_flatten_with_path(_to_host(tree))
    return [(jax.tree_util.keystr(path), np.asarray(x)) for path, x in flat]


def _assert_same_state(got, want, what: str) -> None:
    a, b = _host_leaves(got), _host_leaves(want)
    assert [k for k, _ in a] == [k for k, _ in b], f"{what}: different structure"
    differ = [
        k
        for (k, x), (_, y) in zip(a, b, strict=True)
        if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(x, y, equal_nan=True)
    ]
    assert not differ, f"{what}: {len(differ)} leaves differ, e.g. {differ[:5]}"


def _rows_with(run_dir: pathlib.Path, key: str) -> list[dict]:
    return [r for r in logs.read_metrics(run_dir) if key in r]


def _strip_timing(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def _child_env() -> dict[str, str]:
    env = dict(os.environ)  # conftest.py set JAX_COMPILATION_CACHE_DIR: children share the cache
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _train_argv(iterations: int, checkpoint_every: int) -> list[str]:
    """`train` of the tiny preset into ./run, evaluating only at the end."""
    return (
        f"train locomotion --preset tiny --steps {iterations * B} --eval-every 0 "
        f"--checkpoint-every {checkpoint_every} --run-dir run --quiet"
    ).split()


def _cli_command(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "mjx_skills.cli", *args]


def _spawn(args: list[str], cwd: pathlib.Path, log: pathlib.Path) -> subprocess.Popen:
    with log.open("w") as f:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(
            _cli_command(args), cwd=cwd, env=_child_env(), stdout=f, stderr=subprocess.STDOUT
        )


def _wait_for(cond, proc: subprocess.Popen, log: pathlib.Path, timeout: float, poll=0.02):
    """Poll `cond()` until true; fail if `proc` exits first or `timeout` passes."""
    deadline = time.monotonic() + timeout
    while not cond():
        if proc.poll() is not None:
            pytest.fail(f"the child exited ({proc.returncode}) early:\n{log.read_text()[-3000:]}")
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:.0f} s:\n{log.read_text()[-3000:]}")
        time.sleep(poll)


@contextlib.contextmanager
def _reaped(proc: subprocess.Popen):
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=60)


def _run_cli(args: list[str], cwd: pathlib.Path, timeout: float = 300):
    return subprocess.run(
        _cli_command(args),
        cwd=cwd,
        env=_child_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _template() -> tuple[Run, object]:
    run = Run.build(TINY)
    return run, _to_host(run.initial_state())


def _restore_alone(run_dir: pathlib.Path, step: int, scratch: pathlib.Path):
    """Restore checkpoint `step` of `run_dir` on its own (a copy holding only that step)."""
    one = scratch / f"only-{step}"
    shutil.copytree(
        run_dir / checkpoint.CHECKPOINT_DIR / str(step),
        one / checkpoint.CHECKPOINT_DIR / str(step),
    )
    run, template = _template()
    return checkpoint.restore_latest(one, template, expect=run.checkpoint_identity())


def _damage(step_dir: pathlib.Path, mode: str) -> None:
    """Damage the files of one checkpoint folder."""
    files = sorted(p for p in step_dir.rglob("*") if p.is_file())
    data = [p for p in files if "/d/" in str(p)]  # the OCDBT array data
    rng = random.Random(mode)
    for p in {"garbage": files, "truncated": files, "empty": files}.get(mode, data):
        raw = p.read_bytes()
        if mode == "garbage":
            p.write_bytes(rng.randbytes(len(raw)))
        elif mode in ("truncated", "truncated-data"):
            p.write_bytes(raw[: len(raw) // 2])
        elif mode == "empty":
            p.write_bytes(b"")
        elif mode == "zeroed-data":
            p.write_bytes(bytes(len(raw)))
        elif mode == "deleted-data":
            p.unlink()
        else:
            raise ValueError(mode)


@contextlib.contextmanager
def _tmpfs(path: pathlib.Path, size: str):
    """A tmpfs of `size` at `path` (root only; skips the test where mount is refused)."""
    path.mkdir(parents=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
        capture_output=True,
        text=True,
    )
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
    try:
        yield path
    finally:
        if subprocess.run(["umount", str(path)], capture_output=True).returncode:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)


@contextlib.contextmanager
def _read_only(path: pathlib.Path, fill=None):
    """`path` as a really read-only folder after `fill(path)`: a tmpfs remounted read-only,
    else an immutable folder (chattr +i); skips where neither works."""
    path.mkdir(parents=True)
    mounted = not subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(path)], capture_output=True
    ).returncode
    try:
        if fill:
            fill(path)
        if mounted:
            r = subprocess.run(["mount", "-o", "remount,ro", str(path)], capture_output=True)
        else:
            r = subprocess.run(["chattr", "+i", str(path)], capture_output=True)
        if r.returncode:
            why = r.stderr.decode(errors="replace").strip()
            pytest.skip(f"cannot make a read-only folder here (tmpfs mount, chattr +i): {why}")
        yield path
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)
        else:
            subprocess.run(["chattr", "-i", str(path)], capture_output=True)


# --- fixtures --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> pathlib.Path:
    """A finished tiny run: 6 iterations, checkpoints 2, 4, 6 (tiny keeps the newest 3)."""
    run_dir = tmp_path_factory.mktemp("tiny") / "run"
    train(override(TINY, total_steps=6 * B), run_dir, say=_quiet)
    assert checkpoint.steps(run_dir) == [2, 4, 6]
    return run_dir


def test_config_json_names_the_action_scale_the_run_used(tiny_run):
    assert json.loads((tiny_run / logs.CONFIG).read_text())["env"]["action_scale"] == 0.5


def _copy_run(src: pathlib.Path, dst: pathlib.Path) -> pathlib.Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("tb"))
    return dst


# --- 5. numerical faults ---------------------------------------------------------------
# (first: it compiles the tiny iteration in-process and so fills the persistent cache
# that the subprocesses below load it from)


def test_nan_and_runaway_envs_are_reset_and_never_reach_the_gradients():
    run = Run.build(TINY)
    clean = _to_host(run.initial_state())
    phys = clean.env_state.physics
    qpos, qvel = np.array(phys.qpos), np.array(phys.qvel)
    qvel[0, :] = np.nan  # env 0: NaN velocity
    qvel[1, 0] = 1e6  # env 1: a runaway
    qpos[2, 2] = np.inf  # env 2: an infinite height
    faulty = _to_host(clean)  # its own arrays: the iteration donates its input
    faulty = faulty.replace(
        env_state=faulty.env_state.replace(physics=phys.replace(qpos=qpos, qvel=qvel))
    )

    new_clean, _ = run.iteration(ppo.shard_state(clean, run.mesh))
    new, metrics = run.iteration(ppo.shard_state(faulty, run.mesh))
    new, new_clean, metrics = _to_host((new, new_clean, metrics))

    assert metrics["diverged"] >= 3
    assert all(math.isfinite(float(v)) for v in metrics.values()), metrics
    for name in ("params", "opt_state", "normalizer", "curriculum"):
        for path, x in _host_leaves(getattr(new, name)):
            if np.issubdtype(x.dtype, np.floating):
                assert np.all(np.isfinite(x)), f"{name}{path} is not finite"
    es = new.env_state
    for i in range(3):  # reset during the rollout: fresh episode, finite, slow
        assert es.steps[i] < TINY.ppo.unroll_length, (i, es.steps[i])
        assert np.all(np.isfinite(es.physics.qpos[i])) and np.all(np.isfinite(es.obs[i]))
        assert np.all(np.abs(es.physics.qvel[i]) < run.env.config.max_speed)
    # the other envs never saw the fault: bit-for-bit the clean rollout
    clean_physics = dict(_host_leaves(new_clean.env_state.physics))
    for path, x in _host_leaves(es.physics):
        np.testing.assert_array_equal(x[3:], clean_physics[path][3:], err_msg=f"physics{path}")


# --- 3. bad checkpoints ----------------------------------------------------------------

DAMAGE = ["garbage", "truncated", "empty", "truncated-data", "zeroed-data", "deleted-data"]


def test_a_run_saved_by_another_version_is_named_so_and_kept(tmp_path):
    """A task whose memory gained a field (the running jump's touched_parts) makes every
    older checkpoint of it unreadable: one reason, said once, and no checkpoint set aside."""
    old = {"memory": {"touched": np.zeros(4, bool)}}
    for step in (2, 4):
        checkpoint.save(tmp_path, step, old, {"iteration": step})
    now = {"memory": {"touched": np.zeros(4, bool), "touched_parts": np.zeros((4, 3), bool)}}
    with pytest.raises(checkpoint.CheckpointError) as e:
        checkpoint.restore_latest(tmp_path, now)
    assert str(e.value) == (
        f"no readable checkpoint in {tmp_path / 'checkpoints'} (2, 4): {checkpoint.OTHER_STRUCTURE}"
    )
    assert checkpoint.steps(tmp_path) == [2, 4]
    assert checkpoint.restore_latest(tmp_path, old).step == 4  # as that version reads it


@pytest.mark.parametrize("mode", DAMAGE)
def test_restore_latest_skips_a_damaged_newest_checkpoint(tiny_run, tmp_path, mode):
    run_dir = _copy_run(tiny_run, tmp_path / "run")
    _damage(run_dir / "checkpoints" / "6", mode)
    run, template = _template()
    restored = checkpoint.restore_latest(run_dir, template, expect=run.checkpoint_identity())
    assert restored.step == 4 and int(restored.state.iteration) == 4
    assert len(restored.skipped) == 1 and str(run_dir / "checkpoints" / "6") in restored.skipped[0]
    _assert_same_state(restored.state, _restore_alone(tiny_run, 4, tmp_path).state, "step 4")


@pytest.mark.parametrize("mode", ["garbage", "truncated"])
def test_cli_resume_continues_from_the_older_checkpoint(
    tiny_run, tmp_path, monkeypatch, capsys, mode
):
    monkeypatch.chdir(tmp_path)
    run_dir = _copy_run(tiny_run, tmp_path / "run")
    _damage(run_dir / "checkpoints" / "6", mode)
    capsys.readouterr()
    rc = main(["train", "--resume", "run", "--steps", str(8 * B), "--quiet"])
    out, err = capsys.readouterr()
    flat = (out + err).replace("\n", "")  # in case the console wraps long lines
    assert rc == 0
    assert "skipping checkpoint run/checkpoints/6" in flat
    assert "resumed run at iteration 4" in flat
    assert _iterations(run_dir) == list(range(1, 9))
    saved = checkpoint.steps(run_dir)
    assert saved[-1] == 8
    for step in saved:
        assert _restore_alone(run_dir, step, tmp_path).step == step


@pytest.fixture(scope="module")
def damaged_cli(tiny_run, tmp_path_factory):
    """`damaged_cli(mode)`: `train --resume` (a real subprocess: real stderr) on a run whose
    checkpoints are all damaged (every file garbage, or only the array data zeroed), once
    per mode. Returns (completed process, snapshot before, snapshot after)."""
    done = {}

    def run(mode: str):
        if mode not in done:
            cwd = tmp_path_factory.mktemp(f"all-{mode}")
            run_dir = _copy_run(tiny_run, cwd / "run")
            for step in checkpoint.steps(run_dir):
                _damage(run_dir / "checkpoints" / str(step), mode)
            before = _snapshot(run_dir)
            r = _run_cli(["train", "--resume", "run", "--steps", str(8 * B), "--quiet"], cwd)
            done[mode] = r, before, _snapshot(run_dir)
        return done[mode]

    return run


@pytest.mark.parametrize("mode", ["garbage", "zeroed-data"])
def test_cli_all_checkpoints_damaged_exits_2_naming_the_folder(damaged_cli, mode):
    r, before, after = damaged_cli(mode)
    assert r.returncode == 2, r.stderr[-3000:]
    # (other stderr lines, orbax's, may come after it: see the test below)
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("mjx-skills: error:")]
    assert len(errors) == 1, r.stderr[-3000:]
    assert all(f"run/checkpoints/{s}" in errors[0] for s in (2, 4, 6)), errors[0]
    assert after == before  # nothing written, trimmed, moved or deleted


@pytest.mark.parametrize("mode", ["garbage", "zeroed-data"])
def test_cli_all_checkpoints_damaged_prints_one_stderr_line(damaged_cli, mode):
    r, _, _ = damaged_cli(mode)
    assert "Traceback" not in r.stderr  # orbax's 'Event loop is closed' noise
    _one_error_line(r.stderr)


def test_quiet_hook_drops_only_the_damaged_read_noise():
    """asyncio logs 'Task (or Future) exception was never retrieved' when an abandoned tensorstore
    read of a damaged checkpoint is collected, at a moment that depends on the garbage
    collector (CI saw it once); the filter drops that record and nothing else."""
    import logging

    checkpoint.install_quiet_hook()
    checkpoint.install_quiet_hook()  # idempotent
    log = logging.getLogger("asyncio")
    filters = [f for f in log.filters if isinstance(f, checkpoint._DropDamagedReadNoise)]
    assert len(filters) == 1

    def record(msg, exc):
        info = (type(exc), exc, None) if exc is not None else None
        return log.makeRecord("asyncio", logging.ERROR, __file__, 1, msg, None, info)

    lost = "Task exception was never retrieved\nfuture: <Task finished coro=<...>>"
    noise = ValueError('DATA_LOSS: Error opening "zarr" driver: Error reading ...')
    assert not filters[0].filter(record(lost, noise))
    assert filters[0].filter(record(lost, ValueError("some other failure")))
    assert filters[0].filter(record("Executing <Task> took 0.2 seconds", None))
    # the same, logged for a bare Future (CI saw this form too)
    future = "Future exception was never retrieved\nfuture: <Future finished exception=...>"
    assert not filters[0].filter(record(future, noise))
    assert filters[0].filter(record(future, ValueError("some other failure")))


def _edit_config(run_dir: pathlib.Path, group: str, field: str, value) -> None:
    path = run_dir / logs.CONFIG
    config = json.loads(path.read_text())
    (config[group] if group else config)[field] = value
    path.write_text(json.dumps(config, indent=2))


@pytest.mark.parametrize(
    ("group", "field", "value"),
    [("env", "obs", "reduced"), ("ppo", "learning_rate", 1e-3), ("", "task", "backflip")],
    ids=["obs-reduced(shapes differ)", "learning-rate(same shapes)", "another-task"],
)
def test_cli_checkpoint_from_another_config_exits_2(
    tiny_run, tmp_path, monkeypatch, capsys, group, field, value
):
    monkeypatch.chdir(tmp_path)
    run_dir = _copy_run(tiny_run, tmp_path / "run")
    _edit_config(run_dir, group, field, value)
    before = _snapshot(run_dir)
    capsys.readouterr()
    rc = main(["train", "--resume", "run", "--steps", str(8 * B), "--quiet"])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2
    assert "run/checkpoints/6" in line and ("match" in line or "another run" in line), line
    assert _snapshot(run_dir) == before


def test_cli_checkpoint_from_another_config_names_the_setting(
    tiny_run, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    run_dir = _copy_run(tiny_run, tmp_path / "run")
    _edit_config(run_dir, "env", "obs", "reduced")
    capsys.readouterr()
    assert main(["train", "--resume", "run", "--steps", str(8 * B), "--quiet"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "unreadable" not in line, line
    # names the setting that differs, not the whole config
    assert "obs" in line and "reduced" in line and "learning_rate" not in line, line


# --- 6. disk faults --------------------------------------------------------------------


def test_run_dir_under_a_regular_file_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("not a folder")
    before = _snapshot(tmp_path)
    capsys.readouterr()
    argv = ["train", "locomotion", "--preset", "tiny", "--steps", str(B), "--quiet"]
    assert main([*argv, "--run-dir", "afile/run"]) == 2
    assert "afile/run" in _one_error_line(capsys.readouterr().err)
    sweep = f"sweep locomotion --preset tiny --obs full --net small --steps {B} --quiet"
    assert main([*sweep.split(), "--sweep-dir", "afile/sweep"]) == 2
    assert "afile/sweep" in _one_error_line(capsys.readouterr().err)
    assert _snapshot(tmp_path) == before


def test_checkpoint_write_failing_mid_run_exits_2_and_keeps_the_last_good(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    real_save, calls = checkpoint.save, []

    def failing_save(*args, **kwargs):
        calls.append(args[1])
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(*args, **kwargs)

    monkeypatch.setattr(checkpoint, "save", failing_save)
    argv = _train_argv(4, checkpoint_every=1)
    capsys.readouterr()
    assert main(argv) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "No space left" in line and re.search(r"last good checkpoint is \S*\b1\b", line), line
    assert calls == [1, 2]
    run, template = _template()
    restored = checkpoint.restore_latest(tmp_path / "run", template, run.checkpoint_identity())
    assert restored.step == 1 and restored.skipped == []
    # the disk has room again: the run continues from checkpoint 1
    monkeypatch.setattr(checkpoint, "save", real_save)
    assert main(["train", "--resume", "run", "--quiet"]) == 0
    assert _iterations(tmp_path / "run") == [1, 2, 3, 4]


def test_a_really_full_disk_mid_run_exits_2_and_keeps_the_last_good(
    tiny_run, tmp_path, monkeypatch, capsys
):
    one_checkpoint = sum(p.stat().st_size for p in (tiny_run / "checkpoints/6").rglob("*"))
    size_k = int(one_checkpoint * 1.6) // 4096 * 4  # room for one checkpoint and the logs
    with _tmpfs(tmp_path / "disk", f"{size_k}k") as disk:
        monkeypatch.chdir(disk)
        argv = _train_argv(4, checkpoint_every=1)
        capsys.readouterr()
        rc = main(argv)
        line = _one_error_line(capsys.readouterr().err)
        assert rc == 2 and "No space left" in line and "checkpoint is 1" in line, line
        run, template = _template()
        restored = checkpoint.restore_latest(disk / "run", template, run.checkpoint_identity())
        assert restored.step == 1


def test_new_run_dir_on_a_read_only_folder_exits_2(tmp_path, monkeypatch, capsys):
    with _read_only(tmp_path / "ro") as ro:
        monkeypatch.chdir(tmp_path)
        before = _snapshot(ro)
        capsys.readouterr()
        argv = ["train", "locomotion", "--preset", "tiny", "--steps", str(B), "--quiet"]
        assert main([*argv, "--run-dir", "ro/run"]) == 2
        line = _one_error_line(capsys.readouterr().err)
        assert "ro/run" in line and ("Read-only" in line or "not permitted" in line), line
        assert _snapshot(ro) == before


def test_resume_on_a_read_only_run_dir_exits_2_at_start(tiny_run, tmp_path, monkeypatch, capsys):
    def fill(path):
        _copy_run(tiny_run, path / "run")

    with _read_only(tmp_path / "ro", fill) as ro:
        monkeypatch.chdir(tmp_path)
        before = _snapshot(ro)
        capsys.readouterr()
        rc = main(["train", "--resume", "ro/run", "--steps", str(8 * B), "--quiet"])
        line = _one_error_line(capsys.readouterr().err)
        assert rc == 2 and "ro/run" in line, line
        assert _snapshot(ro) == before


# --- 4. bad input, property-based ------------------------------------------------------


class _WouldTrainForReal(BaseException):
    """Raised in place of training that would compile another configuration (tens of
    seconds on 2 cores) or render frames: such argv are accepted input, not run here."""


def _tiny_shaped(config) -> bool:
    return (config.ppo, config.env, config.eval_envs) == (TINY.ppo, TINY.env, TINY.eval_envs)


MAX_REAL_RUNS = 12  # per command


@pytest.fixture
def guarded_cli(monkeypatch):
    """Let `main` do everything for real up to training; train for real (one iteration)
    only when the config is the tiny one, up to MAX_REAL_RUNS times."""
    real_train, count = train_mod.train, {"real": 0}

    def guarded_train(config, run_dir, resume=False, **kwargs):
        if not _tiny_shaped(config) or count["real"] >= MAX_REAL_RUNS:
            raise _WouldTrainForReal
        count["real"] += 1
        return real_train(config, run_dir, resume=resume, **kwargs | {"stop_after": 1})

    def no_rollout(*_args, **_kwargs):
        raise _WouldTrainForReal

    monkeypatch.setattr(train_mod, "train", guarded_train)
    monkeypatch.setattr(sweep_mod, "train", guarded_train)
    monkeypatch.setattr(render_mod, "rollout", no_rollout)
    return count


@pytest.fixture(scope="module")
def input_fixtures(tiny_run, tmp_path_factory) -> dict[str, pathlib.Path]:
    """Read-only inputs for plot/render: a run, a sweep, and damaged look-alikes."""
    root = tmp_path_factory.mktemp("inputs")
    sweep = root / "sweep"
    _copy_run(tiny_run, sweep / "fo-sn-seed0")
    (sweep / "sweep.json").write_text(json.dumps({"runs": [{"run_dir": "fo-sn-seed0"}]}))
    no_ckpt = root / "no-checkpoints"
    no_ckpt.mkdir()
    shutil.copy(tiny_run / logs.CONFIG, no_ckpt)
    bad_json = root / "bad-config"
    bad_json.mkdir()
    (bad_json / logs.CONFIG).write_text("{not json")
    no_rows = _copy_run(tiny_run, root / "no-metrics")
    (no_rows / logs.METRICS).write_text("")
    missing_run = root / "sweep-missing-run"
    missing_run.mkdir()
    (missing_run / "sweep.json").write_text(json.dumps({"runs": [{"run_dir": "gone"}]}))
    return {
        "@RUN": tiny_run,
        "@SWEEP": sweep,
        "@NOCKPT": no_ckpt,
        "@BADCONFIG": bad_json,
        "@NOROWS": no_rows,
        "@MISSINGRUN": missing_run,
    }


def _pick(valid: list[str], invalid: list[str] = ()):
    """A valid or (as likely) an invalid value."""
    if not invalid:
        return st.sampled_from(valid)
    return st.one_of(st.sampled_from(valid), st.sampled_from(invalid))


def _mostly(usual: str, others: list[str]):
    """`usual` two times in three, else one of `others` (None: the option is left out)."""
    return st.sampled_from([usual] * 2 * len(others) + others)


BAD_INT = ["-1", "abc", "1.5", "nan", "inf", "", "1e3", "0x10", str(-(10**30))]
BAD_FLOAT = ["nan", "inf", "-inf", "abc", "", "1e400", "1e30", "-1"]


class Grammar:
    """argv of one command: positionals, options that are usually there (None: left out),
    up to 3 further options, and a trailing flag."""

    def __init__(self, positional, fixed: dict, optional: dict, flags):
        self.positional, self.fixed, self.optional, self.flags = positional, fixed, optional, flags


TRAIN = Grammar(
    positional=_mostly(["locomotion"], [[], ["flip"], ["Locomotion"], [""], ["-"]]),
    fixed={
        "--preset": _mostly("tiny", [None, "cpu", "huge", ""]),
        "--steps": _mostly("16", [None, "1", str(3 * B), HUGE, "0", "-1", "abc", "nan"]),
        "--run-dir": _mostly(
            "run", [None, "deep/er/run", "afile", "afile/run", "emptydir", "@RUN", "nope/x", ""]
        ),
    },
    optional={
        "--num-envs": _pick(["16", "32", HUGE], ["0", "3"] + BAD_INT),
        "--obs": _pick(["full", "reduced"], ["FULL", "none", ""]),
        "--net": _pick(["small", "large", "8,8", HUGE], ["0", "abc", ",", "1,0", "-1"]),
        "--seed": _pick(["0", "7", "2147483647"], ["2147483648", HUGE] + BAD_INT),
        "--unroll-length": _pick(["16", "8", HUGE], ["0"] + BAD_INT),
        "--minibatches": _pick(["2", "4"], ["0", "3", "32", HUGE] + BAD_INT),
        "--epochs": _pick(["2", "1", HUGE], ["0"] + BAD_INT),
        "--learning-rate": _pick(["0.0003", "0.001"], ["0", "2"] + BAD_FLOAT),
        "--eval-every": _pick(["0", "1", "5", HUGE], BAD_INT),
        "--checkpoint-every": _pick(["1", "3", HUGE], ["0"] + BAD_INT),
        "--filter-cutoff": _pick(["5.0", "7.4"], ["7.5", "0"] + BAD_FLOAT),
        "--action-scale": _pick(["0.5", "0.8", "3"], ["0", "3.5"] + BAD_FLOAT),
        "--mu-init": _pick(["0", "0.5", "1"], ["1.5", "-0.1"] + BAD_FLOAT),
        # valid: the default only (another window compiles another iteration)
        "--curriculum-window": _pick(["1"], ["-1", "101"] + BAD_FLOAT),
        # invalid only: a valid retreat compiles another iteration (1e9 is above R_bar)
        "--curriculum-retreat": st.sampled_from(["1e9", "nan", "inf", "-inf", "abc", ""]),
        "--entropy-cost-final": st.sampled_from(["-1", "2", "nan", "abc", ""]),  # invalid only
        "--devices": _pick(["1"], ["0", "2", HUGE] + BAD_INT),
        "--impl": _pick(["jax"], ["cuda", ""] + ([] if HAS_WARP else ["warp"])),
        "--resume": _pick(["@RUN"], ["nope", "afile", "emptydir", "@NOCKPT", "@BADCONFIG"]),
    },
    flags=_mostly(["--quiet"], [[], ["--bogus"], ["--steps=abc"], ["-h"]]),
)
SWEEP = Grammar(
    positional=_mostly(["locomotion"], [[], ["flip"], [""]]),
    fixed={
        "--preset": _mostly("tiny", [None, "cpu", "huge"]),
        "--obs": _mostly("full", [None, "reduced", "full,full", "bogus", ",", "", "full,x"]),
        "--net": _mostly("small", [None, "large", "small,large", "0", "abc", ",", HUGE]),
        "--steps": _mostly("16", [None, HUGE, "0", "-1", "abc"]),
        "--sweep-dir": _mostly("sw", [None, "deep/sw", "afile", "afile/sw", "emptydir", ""]),
    },
    optional={
        "--seeds": _pick(["1", "2", "3"], ["0", "1001", HUGE] + BAD_INT),
        "--first-seed": _pick(["0", "1", "5"], ["2147483647", HUGE] + BAD_INT),
        "--num-envs": _pick(["16", "24", HUGE], ["0", "3"] + BAD_INT),
    },
    flags=_mostly(["--quiet"], [[], ["--bogus"]]),
)
PLOT = Grammar(
    positional=st.lists(
        _mostly(
            "@RUN",
            [
                "@SWEEP",
                "@NOROWS",
                "@MISSINGRUN",
                "@BADCONFIG",
                "@NOCKPT",
                "afile",
                "emptydir",
                "nope",
                "",
            ],
        ),
        max_size=3,
    ),
    fixed={
        "--out": _mostly(
            "p.png",
            [
                None,
                "p.svg",
                "new/p.png",
                "p.txt",
                "p.jpg",
                "afile/p.png",
                "new/p.txt",
                "emptydir",
                "p",
            ],
        ),
    },
    optional={
        "--x": _pick(["env_steps", "wall_s"], ["mu", ""]),
        "--y": _pick(["curriculum", "return", "success"], ["loss", ""]),
    },
    flags=_mostly([], [["--bogus"]]),
)
RENDER = Grammar(
    positional=_mostly(
        ["@RUN"], [[], ["@NOCKPT"], ["@BADCONFIG"], ["afile"], ["nope"], ["emptydir"], ["@SWEEP"]]
    ),
    fixed={"--out": _mostly("v.gif", [None, "v.mp4", "v.avi", "v", "new/v.gif"])},
    optional={
        "--sheet": _pick(["s.png", "new/s.png"], ["s.jpg"]),
        "--mu": _pick(["1.0", "0", "0.5"], ["1.5", "-0.1"] + BAD_FLOAT),
        "--episodes": _pick(["1", "2", HUGE], ["0"] + BAD_INT),
        "--camera": _pick(["track"], ["nope"]),
        "--every": _pick(["4", "50", HUGE], ["0"] + BAD_INT),
        "--size": _pick(["320x240", "16x16"], ["15x15", "4097x16", "abc", "10x", "-16x16"]),
        "--seed": _pick(["0", "7"], ["2147483648", HUGE] + BAD_INT),
    },
    flags=_mostly([], [["--bogus"], ["--best"], ["--stochastic"]]),
)


@st.composite
def argv_for(draw, command: str, grammar: Grammar):
    groups = [[name, v] for name, values in grammar.fixed.items() if (v := draw(values))]
    names = draw(st.lists(st.sampled_from(sorted(grammar.optional)), max_size=3, unique=True))
    groups += [[name, draw(grammar.optional[name])] for name in names]
    groups += [flag for flag in [draw(grammar.flags)] if flag]
    order = draw(st.permutations(range(len(groups))))
    return [command, *draw(grammar.positional), *(t for i in order for t in groups[i])]


def _check_bad_input_contract(argv, tmp_path, inputs, monkeypatch, capsys, seen: dict) -> None:
    """main(argv) returns 0 or 2; 2 means one 'mjx-skills: error:' line and no new folder."""
    seen["n"] = seen.get("n", 0) + 1
    scratch = tmp_path / f"ex{seen['n']}"
    scratch.mkdir()
    (scratch / "afile").write_text("a regular file")
    (scratch / "emptydir").mkdir()
    argv = list(argv)
    if "@RUN" in argv:  # a private copy: a resume may write to it
        copy = str(_copy_run(inputs["@RUN"], scratch / "copy"))
        argv = [copy if a == "@RUN" else a for a in argv]
    argv = [str(inputs[a]) if a in inputs else a for a in argv]
    note(f"argv = {argv}")
    monkeypatch.chdir(scratch)
    before = _dirs(scratch)
    capsys.readouterr()
    try:
        rc = main(argv)
    except _WouldTrainForReal:
        event("accepted: would compile another configuration or render")
        seen["accepted"] = seen.get("accepted", 0) + 1
        return
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert rc in (0, 2), (rc, err)
    event(f"exit {rc}")
    seen[rc] = seen.get(rc, 0) + 1
    if rc == 2:
        _one_error_line(err)
        assert _dirs(scratch) == before, "a failing call left a new folder"


BAD_INPUT_SETTINGS = dict(
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.mark.parametrize(
    ("command", "grammar", "examples"),
    [("train", TRAIN, 60), ("sweep", SWEEP, 25), ("plot", PLOT, 50), ("render", RENDER, 25)],
    ids=["train", "sweep", "plot", "render"],
)
def test_bad_input_exits_0_or_2_with_one_line(
    command, grammar, examples, tmp_path, input_fixtures, guarded_cli, monkeypatch, capsys
):
    seen: dict = {}

    @settings(max_examples=examples, **BAD_INPUT_SETTINGS)
    @given(argv=argv_for(command, grammar))
    def check(argv):
        _check_bad_input_contract(argv, tmp_path, input_fixtures, monkeypatch, capsys, seen)

    check()
    if os.environ.get("MJX_SKILLS_TEST_REPORT"):
        with capsys.disabled():
            print(f"\n  {command}: outcomes {seen}, trained for real {guarded_cli['real']}")
    # the strategies reach both sides: input rejected, and input accepted (run or not)
    assert seen.get(2, 0) >= examples // 5, seen
    assert seen.get(0, 0) + seen.get("accepted", 0) >= 2, seen
    if command in ("train", "sweep"):
        assert guarded_cli["real"] >= 1, seen


def test_trivial_argv_exit_codes(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for argv, want in [
        ([], 2),
        (["bogus"], 2),
        (["--help"], 0),
        (["train", "-h"], 0),
        (["tasks"], 0),
        (["tasks", "--json"], 0),
        (["tasks", "--bogus"], 2),
    ]:
        capsys.readouterr()
        assert main(argv) == want, argv
        if want == 2:
            _one_error_line(capsys.readouterr().err)
    assert not any(tmp_path.iterdir())


HUGE_CASES = {
    "train --num-envs": ["train", "locomotion", "--num-envs", HUGE],
    "train --unroll-length": ["train", "locomotion", "--unroll-length", HUGE],
    "train --epochs": ["train", "locomotion", "--epochs", HUGE],
    "train --net": ["train", "locomotion", "--net", HUGE],
    "sweep --seeds": ["sweep", "locomotion", "--obs", "full", "--net", "small", "--seeds", HUGE],
    "sweep --first-seed": ["sweep", "locomotion", "--obs", "full", "--first-seed", HUGE],
    "render --episodes": ["render", "@RUN", "--out", "v.gif", "--episodes", HUGE],
}


@pytest.mark.parametrize("case", list(HUGE_CASES))
def test_huge_sizes_exit_2(case, tiny_run, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = [str(tiny_run) if a == "@RUN" else a for a in HUGE_CASES[case]]
    if argv[0] == "train":
        argv += ["--preset", "tiny", "--steps", "16", "--run-dir", "run", "--quiet"]
    if argv[0] == "sweep":
        argv += ["--preset", "tiny", "--steps", "16", "--sweep-dir", "sw", "--quiet"]
    capsys.readouterr()
    try:
        rc = main(argv)
    finally:
        created = sorted(p.name for p in tmp_path.iterdir())
    _one_error_line(capsys.readouterr().err)
    assert rc == 2 and created == []


@pytest.mark.parametrize("out", ["afile/p.png", "new/dir/p.txt"])
def test_plot_bad_out_exits_2_and_creates_nothing(out, tiny_run, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a regular file")
    capsys.readouterr()
    try:
        rc = main(["plot", str(tiny_run), "--out", out])
    finally:
        left = sorted(p.name for p in tmp_path.iterdir())
    _one_error_line(capsys.readouterr().err)
    assert rc == 2 and left == ["afile"]


def test_plot_reports_the_file_it_wrote(tiny_run, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "figs").mkdir()
    capsys.readouterr()
    rc = main(["plot", str(tiny_run), "--out", "figs"])
    out, err = capsys.readouterr()
    if rc == 2:
        _one_error_line(err)
        return
    wrote = re.search(r"wrote (\S+)", out).group(1)
    assert rc == 0 and (tmp_path / wrote).is_file(), out


# --- 1. crash safety: SIGKILL at random moments ----------------------------------------

KILL_ITERATIONS = 40


def test_sigkill_at_random_moments_then_resume_ends_like_an_uninterrupted_run(tmp_path, capsys):
    n = KILL_ITERATIONS
    config = override(TINY, total_steps=n * B, eval_every=0, checkpoint_every=1)
    ref_dir = tmp_path / "reference"
    train(override(config, checkpoint_every=n), ref_dir, say=_quiet)  # in-process, one save

    run_dir, rng, report = tmp_path / "run", random.Random(1234), []
    first = _train_argv(n, checkpoint_every=1)
    resume = ["train", "--resume", "run", "--quiet"]
    for k, how in enumerate(
        ["after a random delay", "mid checkpoint write", "after a random delay"]
    ):
        target = _last_iteration(run_dir) + rng.randint(3, 10)  # a row of the new process
        log = tmp_path / f"segment{k}.log"
        t0 = time.monotonic()
        with _reaped(_spawn(first if k == 0 else resume, tmp_path, log)) as proc:
            _wait_for(lambda: _last_iteration(run_dir) >= target, proc, log, timeout=240)  # noqa: B023
            t_row = time.monotonic() - t0
            if how == "mid checkpoint write":
                _wait_for(lambda: _tmp_entries(run_dir, target), proc, log, timeout=60, poll=0.002)  # noqa: B023
            else:
                time.sleep(rng.uniform(0.0, 0.6))
            proc.kill()
            assert proc.wait(timeout=60) == -signal.SIGKILL
        report.append(
            f"kill {k} ({how}) at row {_last_iteration(run_dir)}, {t_row:.1f} s to row "
            f"{target}; checkpoints {checkpoint.steps(run_dir)}, temp {_tmp_entries(run_dir)}"
        )
    if not _tmp_entries(run_dir):  # make sure a half-written checkpoint is left for resume
        newest = checkpoint.steps(run_dir)[-1]
        half = run_dir / "checkpoints" / f"{newest + 1}.orbax-checkpoint-tmp"
        shutil.copytree(run_dir / "checkpoints" / str(newest), half)
        _damage(half, "truncated-data")
        report.append(f"planted {half.name}")
    (run_dir / "metrics.tmp").write_text('{"iteration": 9')  # a resume's trim cut short

    log = tmp_path / "final.log"
    t0 = time.monotonic()
    with _reaped(_spawn(resume, tmp_path, log)) as proc:
        assert proc.wait(timeout=300) == 0, log.read_text()[-3000:]
    report.append(f"final segment {time.monotonic() - t0:.1f} s")
    compile_s = {r["iteration"]: round(r["compile_s"], 1) for r in _rows_with(run_dir, "compile_s")}
    report.append(f"first iteration of a process (compile or cache load), s: {compile_s}")

    lines = (run_dir / logs.METRICS).read_text().splitlines()
    rows = [json.loads(line) for line in lines]  # every line whole
    assert [r["iteration"] for r in rows] == list(range(1, n + 1))
    assert _strip_timing(rows) == _strip_timing(logs.read_metrics(ref_dir))
    saved = checkpoint.steps(run_dir)
    assert saved[-1] == n and len(saved) == TINY.keep_checkpoints
    for step in saved:
        restored = _restore_alone(run_dir, step, tmp_path)
        assert restored.step == step and restored.skipped == []
        assert int(restored.meta["iteration"]) == step
    run, template = _template()
    got = checkpoint.restore_latest(run_dir, template, expect=run.checkpoint_identity())
    want = checkpoint.restore_latest(ref_dir, template, expect=run.checkpoint_identity())
    assert got.step == want.step == n
    _assert_same_state(got.state, want.state, "killed-and-resumed vs uninterrupted")
    if os.environ.get("MJX_SKILLS_TEST_REPORT"):
        with capsys.disabled():
            print("\n  " + "\n  ".join(report))


# --- 2. SIGINT -------------------------------------------------------------------------


def test_sigint_saves_a_checkpoint_exits_0_and_resumes(tmp_path, monkeypatch, capsys):
    run_dir, log = tmp_path / "run", tmp_path / "sigint.log"
    argv = _train_argv(200, checkpoint_every=1000)
    with _reaped(_spawn(argv, tmp_path, log)) as proc:
        _wait_for(lambda: _last_iteration(run_dir) >= 2, proc, log, timeout=240)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=120) == 0, log.read_text()[-3000:]
    text = log.read_text()
    assert "Traceback" not in text
    m = re.search(r"SIGINT: saved checkpoint at iteration (\d+)", text.replace("\n", " "))
    assert m, text[-2000:]
    stopped = int(m.group(1))
    assert checkpoint.steps(run_dir) == [stopped]
    assert _iterations(run_dir) == list(range(1, stopped + 1))

    monkeypatch.chdir(tmp_path)
    assert main(["train", "--resume", "run", "--steps", str((stopped + 2) * B), "--quiet"]) == 0
    assert "resumed run at iteration" in capsys.readouterr().err.replace("\n", " ")
    assert _iterations(run_dir) == list(range(1, stopped + 3))
    assert checkpoint.steps(run_dir)[-1] == stopped + 2
