"""Checkpoints of the whole training state, with orbax.

A checkpoint holds the `TrainState` (network params, optimizer state, normaliser, env
state, curriculum state, RNG, iteration) and a JSON record of the run config, so a resume
continues exactly where the run stopped. Orbax writes each step into a temporary folder
and renames it when complete, so a crash mid-write leaves the previous checkpoints intact.
Restoring walks from the newest step back and skips any that cannot be read.

Beside the rolling `checkpoints/` a run keeps `best/`: the one state that scored best on
the target task (mu = 1) at an evaluation, so a policy that later collapses (RL runs do)
can still be evaluated and rendered.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import logging
import pathlib
import shutil
import sys
import time
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from mjx_skills.config import flatten

CHECKPOINT_DIR = "checkpoints"
BEST_DIR = "best"


class CheckpointError(Exception):
    """A checkpoint is missing, unreadable or belongs to another run."""


@dataclasses.dataclass
class Restored:
    state: Any
    meta: dict
    step: int
    skipped: list[str]  # "folder: why" for newer checkpoints that could not be used
    skipped_steps: list[int]


def _manager(
    run_dir: pathlib.Path, keep: int = 3, folder: str = CHECKPOINT_DIR
) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(
        max_to_keep=keep, create=True, enable_async_checkpointing=False
    )
    return ocp.CheckpointManager(run_dir.absolute() / folder, options=options)


def steps(run_dir: pathlib.Path, folder: str = CHECKPOINT_DIR) -> list[int]:
    """Completed checkpoint steps in a run dir's `folder`, oldest first."""
    root = pathlib.Path(run_dir) / folder
    if not root.is_dir():
        return []
    return sorted(int(p.name) for p in root.iterdir() if p.name.isdigit() and p.is_dir())


def save(
    run_dir: pathlib.Path,
    step: int,
    state: Any,
    meta: dict,
    keep: int = 3,
    folder: str = CHECKPOINT_DIR,
) -> None:
    """Write `state` (fetched to host memory first) and `meta` as checkpoint `step` in
    `folder`, keeping the newest `keep` there."""
    host_state = jax.device_get(state)
    run_dir = pathlib.Path(run_dir)
    with _quiet_absl():
        _save(run_dir, step, host_state, meta, keep, folder)


def _save(
    run_dir: pathlib.Path, step: int, host_state: Any, meta: dict, keep: int, folder: str
) -> None:
    manager = _manager(run_dir, keep, folder)
    try:
        manager.save(
            step,
            args=ocp.args.Composite(
                state=ocp.args.PyTreeSave(host_state), meta=ocp.args.JsonSave(meta)
            ),
            force=True,
        )
        manager.wait_until_finished()
    except Exception as e:  # noqa: BLE001  (a full disk reaches us as tensorstore's ValueError)
        for tmp in (run_dir / folder).glob(f"{step}.orbax-checkpoint-tmp*"):
            shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(e, OSError):
            raise
        if "os_error_code=28" in str(e).replace("'", "") or "No space left" in str(e):
            raise OSError(errno.ENOSPC, "No space left on device") from e
        raise OSError(_reason(e)) from e
    finally:
        manager.close()


def _read_meta(manager, step: int) -> dict:
    return manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())).meta


def _read_state(manager, step: int, template: Any) -> Any:
    restore_args = jax.tree.map(lambda _: ocp.RestoreArgs(restore_type=np.ndarray), template)
    restored = manager.restore(
        step,
        args=ocp.args.Composite(
            state=ocp.args.PyTreeRestore(item=template, restore_args=restore_args)
        ),
    )
    state = restored.state
    if not same_shapes(template, state):
        raise CheckpointError("its arrays do not match this config's shapes")
    return state


def same_shapes(a: Any, b: Any) -> bool:
    """Whether two states have the same tree structure and each array the same shape and
    dtype: a checkpoint of one restores into the other's config."""
    spec = lambda tree: jax.tree.map(lambda x: (np.shape(x), np.asarray(x).dtype), tree)  # noqa: E731
    return jax.tree.structure(a) == jax.tree.structure(b) and spec(a) == spec(b)


def _is_event_loop_noise(unraisable) -> bool:
    exc = unraisable.exc_value
    return isinstance(exc, RuntimeError) and "Event loop is closed" in str(exc)


NEVER_RETRIEVED = ("Task exception was never retrieved", "Future exception was never retrieved")


def _is_damaged_read_noise(record: logging.LogRecord) -> bool:
    """asyncio's 'Task (or Future) exception was never retrieved' for a tensorstore read of
    a damaged checkpoint that orbax abandoned (we report the damage ourselves, in one line).
    Which of the two asyncio logs depends on timing: CI saw both."""
    exc = record.exc_info[1] if record.exc_info else None
    message = record.getMessage()
    text = message + (str(exc) if exc is not None else "")
    damaged = "DATA_LOSS" in text or "tensorstore_spec" in text
    return message.startswith(NEVER_RETRIEVED) and damaged


class _DropDamagedReadNoise(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not _is_damaged_read_noise(record)


def install_quiet_hook() -> None:
    """Reading damaged chunks makes tensorstore's background callbacks raise 'Event loop
    is closed' after orbax is done, sometimes much later, and leaves failed read tasks that
    asyncio logs when they are collected; both are noise (the failure was already
    reported). A process that restores checkpoints (the CLI) installs this once."""
    asyncio_log = logging.getLogger("asyncio")
    if not any(isinstance(f, _DropDamagedReadNoise) for f in asyncio_log.filters):
        asyncio_log.addFilter(_DropDamagedReadNoise())
    previous = sys.unraisablehook
    if getattr(previous, "_mjx_skills_quiet", False):
        return

    def hook(unraisable):
        if not _is_event_loop_noise(unraisable):
            previous(unraisable)

    hook._mjx_skills_quiet = True
    sys.unraisablehook = hook


@contextlib.contextmanager
def _quiet_absl():
    """orbax logs the failures it then raises (a damaged step, a full disk) through absl;
    we report them ourselves, in one line."""
    absl = logging.getLogger("absl")
    level = absl.level
    absl.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        absl.setLevel(level)


@contextlib.contextmanager
def _quiet_restore():
    """Around a restore: absl's log lines, and tensorstore's stray callbacks (above). Those
    can fire long after the restore returned, so the filtering hook stays installed (it
    passes every other unraisable exception on)."""
    install_quiet_hook()
    with _quiet_absl():
        yield


def _differences(saved: dict, expected: dict, absent_as: dict | None = None) -> list[str]:
    """'key: checkpoint X, this run Y' for each flattened key that differs. A key missing
    from `saved` reads as its value in `absent_as` (a field added since that checkpoint)."""
    # compared as JSON sees them (the meta was saved as JSON: tuples come back as lists)
    a, b, d = (flatten(json.loads(json.dumps(x))) for x in (saved, expected, absent_as or {}))
    a = {k: a.get(k, d.get(k)) for k in set(a) | set(b)}
    return [
        f"{k}: checkpoint {a[k]!r}, this run {b.get(k)!r}" for k in sorted(a) if a[k] != b.get(k)
    ]


OTHER_STRUCTURE = (
    "its training state is shaped unlike this version's (saved by another version of "
    "mjx-skills or of the task?)"
)


def _reason(e: Exception) -> str:
    text = str(e).strip()
    if "tree structures do not match" in text:  # orbax, restoring into another pytree
        return OTHER_STRUCTURE
    return (text.splitlines()[0] if text else type(e).__name__)[:160]


def restore_latest(
    run_dir: pathlib.Path,
    template: Any,
    expect: dict | None = None,
    folder: str = CHECKPOINT_DIR,
    absent_as: dict | None = None,
) -> Restored:
    """Restore the newest readable checkpoint in `folder` whose meta matches `expect`.

    `template` is a state of the right structure (host or device arrays). A key of
    `expect` that an older checkpoint's meta lacks counts as its value in `absent_as`
    (the default of a config field added since: what that run was trained with). A checkpoint
    whose meta says it belongs to another run raises at once (it is no damage to skip);
    unreadable ones are skipped and listed. Raises `CheckpointError` naming the folder
    and why when none can be used.
    """
    run_dir = pathlib.Path(run_dir)
    found = steps(run_dir, folder)
    if not found:
        raise CheckpointError(f"no checkpoint in {run_dir / folder}")
    template = jax.device_get(template)
    skipped: list[str] = []
    skipped_steps: list[int] = []
    reasons: list[str] = []
    # the manager reads every step's metadata when built: inside the quiet block too
    with _quiet_restore(), contextlib.closing(_manager(run_dir, folder=folder)) as manager:
        for step in reversed(found):
            where = run_dir / folder / str(step)
            try:
                meta = _read_meta(manager, step)
            except Exception as e:  # noqa: BLE001  (orbax raises many kinds on bad files)
                reasons.append(_reason(e))
                skipped.append(f"{where}: unreadable ({reasons[-1]})")
                skipped_steps.append(step)
                continue
            mismatch = _differences(
                {k: meta[k] for k in expect or {} if k in meta}, expect or {}, absent_as
            )
            if mismatch:
                raise CheckpointError(f"{where} is from another run: {'; '.join(mismatch)}")
            try:
                state = _read_state(manager, step, template)
            except Exception as e:  # noqa: BLE001
                reasons.append(_reason(e))
                skipped.append(f"{where}: unreadable ({reasons[-1]})")
                skipped_steps.append(step)
                continue
            return Restored(
                state=state, meta=meta, step=step, skipped=skipped, skipped_steps=skipped_steps
            )
    if set(reasons) == {OTHER_STRUCTURE}:  # the run is not damaged: said once, not per step
        listed = ", ".join(map(str, sorted(skipped_steps)))
        raise CheckpointError(
            f"no readable checkpoint in {run_dir / folder} ({listed}): {reasons[0]}"
        )
    raise CheckpointError("no readable checkpoint: " + "; ".join(skipped))


def latest_meta(run_dir: pathlib.Path, folder: str = CHECKPOINT_DIR) -> dict | None:
    """The meta of the newest readable checkpoint in `folder` (None: none readable)."""
    run_dir = pathlib.Path(run_dir)
    found = steps(run_dir, folder)
    if not found:
        return None
    with _quiet_restore(), contextlib.closing(_manager(run_dir, folder=folder)) as manager:
        for step in reversed(found):
            try:
                return _read_meta(manager, step)
            except Exception:  # noqa: BLE001, S112  (damaged: try the one before)
                continue
    return None


def set_aside(run_dir: pathlib.Path, step: int) -> pathlib.Path:
    """Move a damaged checkpoint out of the way (kept, renamed), so that the resumed run
    can write that step again."""
    src = run_dir / CHECKPOINT_DIR / str(step)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    dst = run_dir / CHECKPOINT_DIR / f"damaged-{step}-{stamp}"
    n = 1
    while dst.exists():
        n += 1
        dst = run_dir / CHECKPOINT_DIR / f"damaged-{step}-{stamp}-{n}"
    src.rename(dst)
    return dst
