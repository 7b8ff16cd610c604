"""Training end to end on CPU: exact resume, damaged checkpoints, learning, data
parallelism and SIGTERM.

All in-process tests share one tiny config (the `tiny` preset's shapes: the `cfg` fixture,
conftest.py), so the PPO iteration and the evaluator compile once for the whole module
(`Run.build` caches them per shape; seed, total_steps, eval_every and checkpoint_every are
not part of the shape; resuming compiles them once more, see
test_restored_state_matches_the_compiled_signature).
The CLI subprocess runs the same shapes, so it finds them in the persistent compilation
cache that conftest.py sets up. The data-parallel test compiles its own (2 devices).
The options that compile an iteration of their own are tested in test_ppo_options.py,
on the other pytest-xdist worker.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import pathlib
import pickle
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from bench_scripts import benchmark_script
from conftest import TINY_ITERATIONS
from helpers import quiet

from mjx_skills import checkpoint, logs, ppo, stages
from mjx_skills import train as train_module
from mjx_skills.checkpoint import CheckpointError
from mjx_skills.config import PRESETS, TrainConfig, override
from mjx_skills.evaluate import load_run
from mjx_skills.fork import fork
from mjx_skills.tasks import get_task
from mjx_skills.train import (
    Run,
    RunDirError,
    best_score,
    learned_enough,
    load_run_config,
    target_score,
    train,
)

# Damaged checkpoints make orbax's background callbacks raise "Event loop is closed"
# (test_damaged_checkpoint_restores_quietly); pytest would report each as a warning.
pytestmark = pytest.mark.filterwarnings(
    "ignore:(?s).*Event loop is closed:pytest.PytestUnraisableExceptionWarning"
)

ITERATIONS = TINY_ITERATIONS  # what the `cfg` fixture (conftest.py) trains
VOLATILE = {"wall_s", "steps_per_s", "compile_s"}  # timings differ between runs


@pytest.fixture(scope="module")
def run_a(cfg, tmp_path_factory):
    """One uninterrupted run: checkpoints at 2, 4 and 6."""
    run_dir = tmp_path_factory.mktemp("run_a")
    row = train(cfg, run_dir, say=quiet)
    assert row["iteration"] == ITERATIONS
    assert checkpoint.steps(run_dir) == [2, 4, 6]
    return run_dir


@pytest.fixture
def copy_a(run_a, tmp_path):
    """A copy of run A to damage."""
    return pathlib.Path(shutil.copytree(run_a, tmp_path / "run"))


def leaves(tree) -> dict[str, np.ndarray]:
    flat, _ = jax.tree_util.tree_flatten_with_path(jax.device_get(tree))
    return {jax.tree_util.keystr(path): np.asarray(x) for path, x in flat}


def assert_bit_identical(a, b, what: str) -> None:
    la, lb = leaves(a), leaves(b)
    assert la.keys() == lb.keys(), what
    assert la, what
    for k in la:
        x, y = la[k], lb[k]
        assert (x.dtype, x.shape) == (y.dtype, y.shape), f"{what}{k}"
        assert x.tobytes() == y.tobytes(), f"{what}{k} differs"  # NaN-safe, bit-exact


def stable(row: dict, keep_eval: bool) -> dict:
    return {
        k: v
        for k, v in row.items()
        if k not in VOLATILE and (keep_eval or not k.startswith("eval"))
    }


def damage(step_dir, mode: str) -> None:
    """Corrupt the state of one checkpoint in place."""
    files = [p for p in (step_dir / "state").rglob("*") if p.is_file()]
    data = [p for p in files if "d" in p.relative_to(step_dir / "state").parts[:-1]]
    assert data, f"no array data files in {step_dir}"
    if mode == "truncate":  # every array chunk cut to nothing
        for p in data:
            p.write_bytes(b"")
    elif mode == "garbage":  # every file of the state overwritten
        for p in files:
            p.write_bytes(b"\x00not a checkpoint\xff" * 4)
    elif mode == "flip":  # bytes flipped inside every array chunk
        for p in data:
            b = bytearray(p.read_bytes())
            for i in range(len(b) // 3, min(len(b), len(b) // 3 + 64)):
                b[i] ^= 0xFF
            p.write_bytes(bytes(b))
    else:
        raise ValueError(mode)


# --- evaluation ----------------------------------------------------------------------------


@pytest.fixture
def compiles():
    """The names of JAX's compile steps (trace, lower, XLA compile) run while the test
    runs, from jax.monitoring."""
    events: list[str] = []

    def listen(name: str, _secs: float, **_kw) -> None:
        if name.startswith("/jax/core/compile/"):
            events.append(name)

    jax.monitoring.register_event_duration_secs_listener(listen)
    yield events
    jax.monitoring.unregister_event_duration_listener(listen)


def test_the_evaluation_runs_what_its_warmup_compiled(cfg, compiles):
    """The warm-up compiles (runs nothing: an evaluation executed beside the iteration
    deadlocked XLA's CPU client), and the evaluation then finds it all cached: no trace,
    lowering or compile of its own. Without the warm-up the same evaluation traces and
    compiles, so the check can fail."""
    run = Run.build(cfg)
    state = run.initial_state()
    run.evaluate.clear_cache()
    run.eval_row(state)
    assert compiles  # traced at least (XLA's compile may come from the persistent cache)

    run.evaluate.clear_cache()
    warm = run.evaluator_warmup(state)
    warm()
    compiles.clear()
    row = run.eval_row(state)
    assert compiles == []
    assert np.isfinite(row["eval_mu1/return"])


def test_training_evaluates_with_its_warmup(cfg, tmp_path):
    """The loop, with its warm-up compiling on the worker, evaluates (at the end here)
    and keeps one executable of the evaluator. That the evaluation reuses the warm-up's
    compile is checked above, where the two can be told apart."""
    run = Run.build(cfg)
    run.evaluate.clear_cache()
    row = train(cfg, tmp_path / "run", say=quiet, stop_after=2)
    assert np.isfinite(row["eval_mu1/return"])
    assert run.evaluate._cache_size() == 1


# --- checkpoint round trip and exact resume ----------------------------------------------


def test_stop_and_resume_is_bit_exact(cfg, template, run_a, tmp_path):
    run_b = tmp_path / "run_b"
    row = train(cfg, run_b, stop_after=2, say=quiet)
    assert row["iteration"] == 2 and checkpoint.steps(run_b) == [2]
    said = []
    row = train(cfg, run_b, resume=True, stop_after=2, say=said.append)
    assert row["iteration"] == 4 and checkpoint.steps(run_b) == [2, 4]
    assert any("resumed" in s and "iteration 2" in s for s in said), said
    row = train(cfg, run_b, resume=True, say=quiet)
    assert row["iteration"] == ITERATIONS and checkpoint.steps(run_b) == [2, 4, 6]

    a = checkpoint.restore_latest(run_a, template)
    b = checkpoint.restore_latest(run_b, template)
    assert a.step == b.step == ITERATIONS and a.skipped == b.skipped == []
    assert a.meta["iteration"] == b.meta["iteration"] == ITERATIONS
    assert a.meta["env_steps"] == ITERATIONS * cfg.ppo.env_steps_per_iteration
    assert int(b.state.iteration) == ITERATIONS
    for field in dataclasses.fields(ppo.TrainState):
        name = field.name
        assert_bit_identical(getattr(a.state, name), getattr(b.state, name), name)
    # spelled out: the curriculum and the RNG are part of what must match
    assert_bit_identical(a.state.curriculum.mu, b.state.curriculum.mu, "curriculum.mu")
    assert_bit_identical(a.state.key, b.state.key, "key")
    # ... and the run really moved away from its initial state
    moved = zip(leaves(a.state.params).values(), leaves(template.params).values(), strict=True)
    assert any(x.tobytes() != y.tobytes() for x, y in moved)

    rows_a, rows_b = logs.read_metrics(run_a), logs.read_metrics(run_b)
    assert [r["iteration"] for r in rows_a] == list(range(1, ITERATIONS + 1))
    assert [r["iteration"] for r in rows_b] == list(range(1, ITERATIONS + 1))
    for ra, rb in zip(rows_a, rows_b, strict=True):
        last = ra["iteration"] == ITERATIONS
        assert stable(ra, keep_eval=last) == stable(rb, keep_eval=last), ra["iteration"]
    assert "eval/return" in rows_a[-1]

    # resuming a finished run trains nothing and keeps the log as it is
    assert train(cfg, run_b, resume=True, say=quiet) == {}
    assert logs.read_metrics(run_b) == rows_b
    assert checkpoint.steps(run_b) == [2, 4, 6]


def test_restored_state_matches_the_compiled_signature(cfg, template, run_a):
    restored = checkpoint.restore_latest(run_a, template)
    state = ppo.shard_state(restored.state, Run.build(cfg).mesh)

    def avals(tree) -> dict:
        flat, _ = jax.tree_util.tree_flatten_with_path(tree)
        return {jax.tree_util.keystr(p): (x.dtype, x.shape, x.weak_type) for p, x in flat}

    fresh, resumed = avals(template), avals(state)
    assert {k: (fresh[k], resumed[k]) for k in fresh if fresh[k] != resumed[k]} == {}


# --- damaged, missing and foreign checkpoints ------------------------------------------


@pytest.mark.parametrize("mode", ["truncate", "garbage"])
def test_damaged_newest_checkpoint_is_skipped(cfg, template, copy_a, mode):
    damage(copy_a / "checkpoints" / "6", mode)
    expect = Run.build(cfg).checkpoint_identity()
    restored = checkpoint.restore_latest(copy_a, template, expect=expect)
    assert restored.step == 4
    assert restored.meta["iteration"] == 4
    assert int(restored.state.iteration) == 4
    assert len(restored.skipped) == 1
    assert str(copy_a / "checkpoints" / "6") in restored.skipped[0]
    assert "unreadable" in restored.skipped[0]


RESTORE_QUIETLY = textwrap.dedent(
    """
    import pathlib, pickle, sys
    from mjx_skills import checkpoint
    template = pickle.loads(pathlib.Path(sys.argv[2]).read_bytes())
    for _ in range(3):
        restored = checkpoint.restore_latest(pathlib.Path(sys.argv[1]), template)
        print("RESTORED", restored.step, flush=True)
    """
)


def test_damaged_checkpoint_restores_quietly(template, copy_a, tmp_path):
    damage(copy_a / "checkpoints" / "6", "flip")
    (tmp_path / "template.pkl").write_bytes(pickle.dumps(jax.device_get(template)))
    (tmp_path / "restore.py").write_text(RESTORE_QUIETLY)
    done = subprocess.run(
        [sys.executable, "restore.py", str(copy_a), "template.pkl"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["RESTORED", "4"] * 3
    assert "Traceback" not in done.stderr, done.stderr[-1000:]


def test_resume_past_damaged_checkpoint(cfg, template, run_a, copy_a):
    damage(copy_a / "checkpoints" / "6", "garbage")
    said = []
    row = train(cfg, copy_a, resume=True, say=said.append)
    assert any("skipping checkpoint" in s for s in said), said
    assert row["iteration"] == ITERATIONS
    redone = checkpoint.restore_latest(copy_a, template)
    assert redone.step == ITERATIONS and redone.skipped == []
    assert_bit_identical(checkpoint.restore_latest(run_a, template).state, redone.state, "")


def test_all_checkpoints_damaged(template, copy_a):
    for step in (2, 4, 6):
        damage(copy_a / "checkpoints" / str(step), "truncate")
    with pytest.raises(CheckpointError) as e:
        checkpoint.restore_latest(copy_a, template)
    message = str(e.value)
    assert "no readable checkpoint" in message
    for step in (2, 4, 6):
        assert str(copy_a / "checkpoints" / str(step)) in message


def test_no_checkpoints(template, tmp_path):
    for run_dir in (tmp_path, tmp_path / "missing"):
        with pytest.raises(CheckpointError) as e:
            checkpoint.restore_latest(run_dir, template)
        assert str(run_dir / "checkpoints") in str(e.value)
    (tmp_path / "checkpoints").mkdir()
    with pytest.raises(CheckpointError, match="no checkpoint"):
        checkpoint.restore_latest(tmp_path, template)
    assert not (tmp_path / "missing").exists()


def test_checkpoint_of_another_run(cfg, template, run_a):
    ours = Run.build(cfg).checkpoint_identity()
    reduced = override(cfg, **{"env.obs": "reduced"})
    cases = {
        "task": ours | {"task": "backflip"},
        "obs": Run.build(reduced).checkpoint_identity(),
        "seed": Run.build(override(cfg, seed=7)).checkpoint_identity(),
    }
    for what, expect in cases.items():
        with pytest.raises(CheckpointError) as e:
            checkpoint.restore_latest(run_a, template, expect=expect)
        message = str(e.value)
        assert "another run" in message, what
        assert str(run_a / "checkpoints" / "6") in message, what
    # the fields that may change on resume do not make it another run
    longer = override(cfg, total_steps=10**6, eval_every=5, checkpoint_every=7)
    assert checkpoint.restore_latest(run_a, template, Run.build(longer).checkpoint_identity())


def test_a_fork_of_the_best_checkpoint_starts_from_it(template, copy_a, tmp_path):
    """A fork of best/ (fork_run.py --best) reads it, not the newest rolling checkpoint."""
    shutil.rmtree(copy_a / checkpoint.CHECKPOINT_DIR / str(ITERATIONS))  # newest now 4
    assert checkpoint.steps(copy_a, checkpoint.BEST_DIR) == [ITERATIONS]
    out = fork(copy_a, tmp_path / "fork", None, {}, best=True)
    assert out["iteration"] == ITERATIONS and out["source"].endswith("best")
    forked = checkpoint.restore_latest(tmp_path / "fork", template)
    best = checkpoint.restore_latest(copy_a, template, folder=checkpoint.BEST_DIR)
    assert int(forked.state.iteration) == ITERATIONS and "score" not in forked.meta
    same = jax.tree.map(np.array_equal, forked.state.params, best.state.params)
    assert all(jax.tree.leaves(same))
    assert fork(copy_a, tmp_path / "newest", None, {})["iteration"] == 4


def test_a_forked_run_resumes_at_the_new_mu_from_the_same_policy(template, run_a, tmp_path):
    """mjx_skills/fork.py: the copy's checkpoint passes --resume's identity check with
    its own config.json, holds the source's policy at the new mu, and keeps the metrics up
    to it; the source is untouched. Bad input to benchmarks/fork_run.py gets one line, exit
    2, and no copy."""
    fork_run = benchmark_script("fork_run")
    dst = tmp_path / "fork"
    out = fork(run_a, dst, 0.5, {})
    assert (out["iteration"], out["mu_after"]) == (ITERATIONS, 0.5)
    forked_run = Run.build(load_run_config(dst))
    forked = checkpoint.restore_latest(dst, template, expect=forked_run.checkpoint_identity())
    source = checkpoint.restore_latest(run_a, template)
    assert float(forked.state.curriculum.mu) == 0.5
    assert float(source.state.curriculum.mu) == out["mu_before"] != 0.5
    same = jax.tree.map(np.array_equal, forked.state.params, source.state.params)
    assert all(jax.tree.leaves(same))
    assert [r["iteration"] for r in logs.read_metrics(dst)] == list(range(1, ITERATIONS + 1))
    assert checkpoint.steps(dst) == [ITERATIONS] and checkpoint.steps(run_a) == [2, 4, 6]
    retreating = fork(run_a, tmp_path / "r", None, {}, retreat=-1.0)
    assert (retreating["curriculum_retreat"], retreating["mu_after"]) == (-1.0, out["mu_before"])
    retreat_run = Run.build(load_run_config(tmp_path / "r"))
    assert retreat_run.config.curriculum_retreat == -1.0
    checkpoint.restore_latest(tmp_path / "r", template, expect=retreat_run.checkpoint_identity())
    patient = fork(run_a, tmp_path / "p", 0.5, {}, retreat=-1.0, patience=3)
    retreat_flags = patient["curriculum_retreat_patience"], patient["curriculum_retreat_depth"]
    assert retreat_flags == (3, None)
    patient_run = Run.build(load_run_config(tmp_path / "p"))
    resumed = checkpoint.restore_latest(
        tmp_path / "p", patient_run.initial_state(), expect=patient_run.checkpoint_identity()
    )
    r = resumed.state.curriculum.retreat  # afresh at the fork: no streak, the peak its mu
    assert (int(r.patience), int(r.failed_windows), float(r.peak_mu)) == (3, 0, 0.5)
    assert float(r.depth) == np.inf and float(resumed.state.curriculum.mu) == 0.5
    # --set: a PPO setting that keeps the state's shapes, written into the fork's config
    capped = fork(run_a, tmp_path / "s", None, {}, settings={"ppo.max_action_std": 0.3})
    assert capped["settings"] == {"ppo.max_action_std": 0.3}
    capped_run = Run.build(load_run_config(tmp_path / "s"))
    assert capped_run.config.ppo.max_action_std == 0.3
    checkpoint.restore_latest(tmp_path / "s", template, expect=capped_run.checkpoint_identity())
    # a curriculum metric: config and saved state judge it, from an empty window
    judged = fork(run_a, tmp_path / "m", None, {}, metric="success", r_bar=0.5)
    assert (judged["curriculum_metric"], judged["curriculum_threshold"]) == ("success", 0.5)
    judged_run = Run.build(load_run_config(tmp_path / "m"))
    expect = judged_run.checkpoint_identity()
    c = checkpoint.restore_latest(tmp_path / "m", template, expect=expect).state.curriculum
    assert (float(c.threshold), float(c.last_episodes)) == (0.5, 0.0)
    assert np.isnan(float(c.last_mean_return)) and float(c.mu) == out["mu_before"]
    # a wider window: each decision pools more episodes, from those pooled so far on
    wide = fork(run_a, tmp_path / "w", None, {}, window=4.0)
    wide_run = Run.build(load_run_config(tmp_path / "w"))
    assert wide["curriculum_min_episodes"] == 4.0 * wide_run.config.ppo.num_envs
    assert wide_run.config.curriculum_window == 4.0
    expect = wide_run.checkpoint_identity()
    kept = checkpoint.restore_latest(tmp_path / "w", template, expect=expect).state.curriculum
    assert float(kept.last_episodes) == float(source.state.curriculum.last_episodes)
    # another seed: the same policy, a fresh key, the seed in the config the evals read
    reseeded = fork(run_a, tmp_path / "z", None, {}, seed=7)
    seeded_run = Run.build(load_run_config(tmp_path / "z"))
    assert reseeded["seed"] == seeded_run.config.seed == 7
    expect = seeded_run.checkpoint_identity()
    seeded = checkpoint.restore_latest(tmp_path / "z", template, expect=expect).state
    assert not np.array_equal(seeded.key, source.state.key)
    fresh = ~np.all(np.array(seeded.env_state.key) == np.array(source.state.env_state.key), -1)
    assert fresh.all()
    same = jax.tree.map(np.array_equal, seeded.params, source.state.params)
    assert all(jax.tree.leaves(same))

    bad = [
        ([str(run_a), str(dst)], "exists"),
        ([str(run_a), str(tmp_path / "b"), "--mu", "2"], "--mu must be in [0, 1]"),
        ([str(run_a), str(tmp_path / "c"), "--task-option", "no_such=1"], "no_such"),
        ([str(tmp_path / "absent"), str(tmp_path / "d")], "not a run dir"),
        ([str(run_a), str(tmp_path / "e"), "--curriculum-retreat", "1e9"], "below R_bar"),
        ([str(run_a), str(tmp_path / "f"), "--curriculum-retreat-depth=2"], "needs a curriculum"),
        (
            [str(run_a), str(tmp_path / "g"), "--curriculum-retreat=-1"]
            + ["--curriculum-retreat-patience=0"],
            "must be in 1..",
        ),
        ([str(run_a), str(tmp_path / "h"), "--set", "ppo.max_action_std=-1"], "max_action_std"),
        ([str(run_a), str(tmp_path / "i"), "--set", "ppo.num_envs=32"], "changes the training"),
        ([str(run_a), str(tmp_path / "j"), "--set", "seed=3"], "takes ppo.* and env.*"),
        ([str(run_a), str(tmp_path / "k"), "--set", "ppo.no_such=1"], "no_such"),
        ([str(run_a), str(tmp_path / "l"), "--curriculum-metric", "landed_flip"], "one of"),
        ([str(run_a), str(tmp_path / "n"), "--curriculum-metric", "success"], "needs a curr"),
        ([str(run_a), str(tmp_path / "o"), "--curriculum-window=-1"], "curriculum window must"),
        ([str(run_a), str(tmp_path / "q"), "--seed=-1"], "seed must be in"),
    ]
    for argv, why in bad:
        err = io.StringIO()
        with (
            mock.patch.object(sys, "argv", ["fork_run.py", *argv]),
            contextlib.redirect_stderr(err),
            pytest.raises(SystemExit) as e,
        ):
            fork_run.main()
        assert e.value.code == 2 and why in err.getvalue(), (argv, err.getvalue())
        assert len(err.getvalue().strip().splitlines()) == 1
    assert not any((tmp_path / n).exists() for n in "bcdefghijklnoq")


def test_a_staged_run_changes_its_settings_once_mu_reaches_each_stage(cfg, tmp_path):
    """mjx_skills/stages.py: at mu 0.5 the first stage applies after one iteration (train's
    until_mu stops there with a checkpoint, the run is forked into itself), the second
    (from 0.9) never comes; the metrics run on unbroken, and a resume applies nothing twice.
    Only the threshold changes: data the compiled iteration reads, so nothing recompiles."""
    steps = cfg.ppo.env_steps_per_iteration
    config = override(cfg, mu_init=0.5, total_steps=3 * steps)
    recipe = stages.parse_stages(
        [
            {"from_mu": 0.5, "curriculum_threshold": 50.0},
            {"from_mu": 0.9, "curriculum_threshold": 60.0},
        ]
    )
    run_dir = tmp_path / "staged"
    applied = stages.train_in_stages(config, run_dir, recipe, say=quiet)
    assert [(a["stage"], a["iteration"], a["mu"]) for a in applied] == [(0, 1, 0.5)]
    assert json.loads((run_dir / stages.STAGES).read_text()) == applied
    assert load_run_config(run_dir).curriculum_threshold == 50.0
    initial = Run.build(load_run_config(run_dir)).initial_state()
    restored = checkpoint.restore_latest(run_dir, initial)
    assert float(restored.state.curriculum.threshold) == 50.0 and restored.step == 3
    assert [r["iteration"] for r in logs.read_metrics(run_dir)] == [1, 2, 3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["staged"]  # no .next / .old left
    assert stages.planned_stages(run_dir) == recipe  # what a resume carries on through
    with pytest.raises(RunDirError, match="already holds a run"):  # a new run never over it
        stages.train_in_stages(config, run_dir, recipe, say=quiet)
    assert stages.applied_stages(run_dir) == applied
    more = override(config, total_steps=5 * steps)
    assert stages.train_in_stages(more, run_dir, recipe, resume=True, say=quiet) == applied
    assert [r["iteration"] for r in logs.read_metrics(run_dir)] == [1, 2, 3, 4, 5]
    assert load_run_config(run_dir).curriculum_threshold == 50.0


def test_a_staged_run_compiles_the_next_stages_iteration_while_it_trains(
    cfg, tmp_path, monkeypatch
):
    """train's `then`: at a stage's start the run the fork will build is built, and its
    iteration handed to the worker to compile; it is the very one the forked run calls (the
    fork's config as predicted). A change the compiled iteration reads as data (the
    threshold) compiles nothing more. One iteration each, so no second program compiles."""
    warmed = []

    def spy(self, state):
        warmed.append(self.iteration)
        return lambda: None

    monkeypatch.setattr(Run, "iteration_warmup", spy)
    config = override(cfg, mu_init=0.5, total_steps=cfg.ppo.env_steps_per_iteration)
    data = stages.parse_stages([{"from_mu": 0.5, "curriculum_threshold": 50.0}])
    stages.train_in_stages(config, tmp_path / "data", data, say=quiet)
    assert warmed == []
    program = stages.parse_stages([{"from_mu": 0.5, "settings": {"ppo.max_action_std": 0.5}}])
    applied = stages.train_in_stages(config, tmp_path / "program", program, say=quiet)
    assert [a["iteration"] for a in applied] == [1]
    forked = Run.build(load_run_config(tmp_path / "program"), task_defaults=False)
    assert forked.config.ppo.max_action_std == 0.5
    assert len(warmed) == 1 and warmed[0] is forked.iteration


@pytest.mark.parametrize(
    "items, problem",
    [
        ([{"from_mu": 0.5}, {"from_mu": 0.4}], "from_mu must increase"),
        ([{"from_mu": 0.0}], "from_mu must be in (0, 1]"),
        ([{"from_mu": 0.3, "learning_rate": 1e-4}], "unknown key(s) learning_rate"),
        ([{"from_mu": 0.3, "settings": {"seed": 1}}], "settings take ppo.* and env.*"),
        ([{"curriculum_threshold": 1.0}], "must be an object with from_mu"),
    ],
)
def test_a_recipe_with_a_bad_stage_is_refused_in_one_line(items, problem):
    with pytest.raises(ValueError, match=re.escape(problem)):
        stages.parse_stages(items)


def test_the_shipped_recipes_validate_at_every_stage():
    """Each curricula/recipes/*.json: its task, preset and every stage's config are valid
    (a typo in a stage would otherwise surface only when training reached it)."""
    recipes = sorted(stages.RECIPES.glob("*.json"))
    assert recipes
    for path in recipes:
        r = stages.load_recipe(path)
        start = override(
            PRESETS[r.preset or "gpu"],
            task=r.task,
            task_options=tuple(r.task_options.items()),
            **r.settings,
        )
        stages.check(start, r.stages)
        bad = dataclasses.replace(r.stages[-1], curriculum_metric="no_such_stat")
        with pytest.raises(ValueError, match="curriculum metric must be one of"):
            stages.check(start, (*r.stages[:-1], bad))


@pytest.mark.parametrize(
    "args, problem",
    [
        (["backflip"], "is for wall_backflip, not backflip"),
        (["wall_backflip", "--set", "ppo.learning_rate=-1"], "learning_rate must be in (0, 1]"),
    ],
)
def test_skills_py_refuses_a_recipe_for_another_task_or_a_bad_setting_before_training(
    args, problem, tmp_path, capsys
):
    skills = benchmark_script("skills")
    argv = ["skills.py", *args, "--recipe", "wall_backflip", "--runs-dir", str(tmp_path)]
    with mock.patch.object(sys, "argv", argv), pytest.raises(SystemExit) as exit:
        skills.main()
    assert exit.value.code == 2 and problem in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing trained


def test_a_noise_curve_recovers_the_mode_as_the_noise_goes_to_zero(run_a, tmp_path):
    """benchmarks/noise_curve.py: every arm evaluates the same start states, so a cap or a
    scale of the std near zero gives the mode's episodes, while the run's own noise (a
    fresh policy's std is ~0.7) gives others. Bad input gets one line, exit 2, no file."""
    noise_curve = benchmark_script("noise_curve")
    out = tmp_path / "curve.json"
    # 8 episodes, as `eval --episodes 8` below: the mode and sampled arms compile what it does
    argv = [str(run_a), "--episodes", "8", "--caps", "1e-6", "--scales", "1e-6", "--out", str(out)]
    with mock.patch.object(sys, "argv", ["noise_curve.py", *argv]):
        noise_curve.main()
    result = json.loads(out.read_text())
    assert (result["checkpoint"], result["mu"], result["episodes"]) == (ITERATIONS, 0.0, 8)
    arms = {row["arm"]: row for row in result["arms"]}
    assert [(r["arm"], r["value"]) for r in result["arms"]] == [
        ("mode", None),
        ("sampled", None),
        ("cap", 1e-6),
        ("scale", 1e-6),
    ]
    mode = arms["mode"]["return"]
    assert arms["cap"]["return"] == pytest.approx(mode, rel=1e-3, abs=1e-3)
    assert arms["scale"]["return"] == pytest.approx(mode, rel=1e-3, abs=1e-3)
    assert abs(arms["sampled"]["return"] - mode) > 1e-2
    bad = [
        ([str(run_a), "--mu", "2"], "--mu must be in [0, 1]"),
        ([str(run_a), "--caps", "0"], "caps and scales > 0"),
        ([str(run_a), "--scales", "x"], "could not convert"),
        ([str(tmp_path / "absent")], "not a run dir"),
    ]
    for args, why in bad:
        err = io.StringIO()
        with (
            mock.patch.object(sys, "argv", ["noise_curve.py", *args, "--out", str(tmp_path / "b")]),
            contextlib.redirect_stderr(err),
            pytest.raises(SystemExit) as e,
        ):
            noise_curve.main()
        assert e.value.code == 2 and why in err.getvalue(), (args, err.getvalue())
        assert len(err.getvalue().strip().splitlines()) == 1
    assert not (tmp_path / "b").exists()


def test_a_task_default_added_since_a_run_was_saved_leaves_it_as_saved(cfg, copy_a, monkeypatch):
    """A task default that came after a run was saved (as the running jump's noise cap
    came after its uncapped runs) is written into new runs only: the saved run resumes,
    forks and evaluates with what it trained with, where building its config afresh
    would refuse its checkpoint as another run's."""
    from mjx_skills import train as train_module

    defaults = train_module.with_task_defaults

    def capped(config):
        return override(defaults(config), **{"ppo.max_action_std": 0.3})

    monkeypatch.setattr(train_module, "with_task_defaults", capped)
    saved = load_run_config(copy_a)
    assert saved.ppo.max_action_std is None
    assert Run.build(saved).config.ppo.max_action_std == 0.3  # a new run gets it
    with pytest.raises(CheckpointError, match="max_action_std: checkpoint None, this run 0.3"):
        train(saved, copy_a, resume=True, say=quiet)
    longer = override(saved, total_steps=saved.total_steps + cfg.ppo.env_steps_per_iteration)
    row = train(longer, copy_a, resume=True, say=quiet, saved=True)
    assert row["iteration"] == ITERATIONS + 1
    assert load_run(copy_a)[0].config.ppo.max_action_std is None  # evaluated as trained
    assert load_run_config(copy_a).ppo.max_action_std is None


def test_a_saved_config_that_names_no_metric_judges_the_tasks(cfg, tmp_path):
    """A config built as saved (no task defaults written in) that names no curriculum
    metric, as a config.json written before its run's first build does, judges the task's:
    the iteration, its log row and the best checkpoint's score all read the same one."""
    assert cfg.curriculum_metric is None
    row = train(cfg, tmp_path / "run", say=quiet, stop_after=1, saved=True)
    assert row["iteration"] == 1 and "curriculum_return" in row


def test_checkpoint_from_before_a_config_field_existed(cfg, template, run_a, tmp_path):
    """A run saved before ppo.desired_kl existed trained at a fixed rate, the field's
    default: it resumes (it read as 'another run: desired_kl None vs 0.0'), but not into a
    run that asks for an adaptive rate. One saved before curriculum_metric existed judged
    the return, though the field's default is now the task's metric: its config.json and
    checkpoint read as the return, with the task's R_bar (threshold None) as then."""
    saved = load_run_config(run_a).to_dict() | {"curriculum_threshold": None}  # as then
    del saved["curriculum_metric"]
    old_config = TrainConfig.from_dict(saved)
    run = Run.build(old_config)
    assert (run.config.curriculum_metric, run.config.curriculum_threshold) == ("return", None)
    meta = checkpoint.latest_meta(run_a)
    meta["config"]["curriculum_threshold"] = None
    del meta["config"]["ppo"]["desired_kl"]
    del meta["config"]["curriculum_metric"]
    old = tmp_path / "old"
    checkpoint.save(old, 6, checkpoint.restore_latest(run_a, template).state, meta)
    with pytest.raises(CheckpointError, match="desired_kl: checkpoint None"):
        checkpoint.restore_latest(old, template, expect=run.checkpoint_identity())
    kept = checkpoint.restore_latest(
        old, template, expect=run.checkpoint_identity(), absent_as=run.identity_defaults()
    )
    assert kept.step == 6
    adaptive = Run.build(override(old_config, **{"ppo.desired_kl": 0.01}))
    with pytest.raises(CheckpointError, match="desired_kl: checkpoint 0.0, this run 0.01"):
        checkpoint.restore_latest(
            old, template, expect=adaptive.checkpoint_identity(), absent_as=run.identity_defaults()
        )


def test_checkpoint_of_another_shape(cfg, run_a):
    other = Run.build(override(cfg, **{"env.obs": "reduced"}))
    with pytest.raises(CheckpointError, match="another run"):
        checkpoint.restore_latest(run_a, other.initial_state(), expect=other.checkpoint_identity())


# --- learning ------------------------------------------------------------------------


def per_step_reward(row: dict, steps_per_iteration: int, penalty: float) -> float:
    """Mean reward per env step of an iteration: the weighted terms minus the penalty of
    the terminations (what the agent maximises; `step_reward` is not in the log)."""
    terms = sum(v for k, v in row.items() if k.startswith("reward/"))
    return terms - penalty * row["terminated"] / steps_per_iteration


LEARN_ITERATIONS = 300
LEARN_SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def learning_runs(cfg, tmp_path_factory) -> dict[int, list[dict]]:
    """LEARN_ITERATIONS of the tiny config per seed: each seed's metrics rows; the same
    compiled iteration for every seed."""
    root = tmp_path_factory.mktemp("learning")
    steps = cfg.ppo.env_steps_per_iteration
    runs = {}
    for seed in LEARN_SEEDS:
        c = override(cfg, seed=seed, total_steps=LEARN_ITERATIONS * steps, checkpoint_every=10**6)
        train(c, root / f"seed{seed}", say=quiet)
        runs[seed] = logs.read_metrics(root / f"seed{seed}")
        assert len(runs[seed]) == LEARN_ITERATIONS
    return runs


def learning_gains(cfg, runs: dict[int, list[dict]]) -> dict[str, float]:
    """Window means (iterations 1-50 vs 201-300) of the tracking reward and of the whole
    per-step reward, averaged over seeds."""
    penalty = float(get_task(cfg.task).params(np.float32(0.0)).termination_penalty)
    steps = cfg.ppo.env_steps_per_iteration
    gains = {"tracking": [], "reward": []}
    for rows in runs.values():
        first, last = rows[:50], rows[200:]
        track = [r["reward/forward_velocity_tracking"] for r in rows]
        gains["tracking"].append(np.mean(track[200:]) - np.mean(track[:50]))
        rew = [per_step_reward(r, steps, penalty) for r in first + last]
        gains["reward"].append(np.mean(rew[len(first) :]) - np.mean(rew[: len(first)]))
    return {k: float(np.mean(v)) for k, v in gains.items()}


def test_the_curriculum_decides_on_windows_of_num_envs_episodes(cfg, learning_runs):
    """The jitted loop pools finished episodes until num_envs of them (the default window)
    have come, over as many iterations as that takes, then decides and starts again: the
    logged window follows that rule exactly, iteration by iteration."""
    need = cfg.curriculum_min_episodes()
    assert need == cfg.ppo.num_envs == 16
    pooled_over = []  # iterations with finished episodes that each decided window pooled
    for rows in learning_runs.values():
        count, total, span = 0.0, 0.0, 0
        for r in rows:
            span += r["episodes"] > 0
            count += r["episodes"]
            total += r["episodes"] * (r["episode_return"] or 0.0)
            if count:
                assert r["curriculum_return"] == pytest.approx(total / count, rel=1e-4, abs=1e-4)
            if r["episodes"] and count >= need:
                count, total, pooled_over = 0.0, 0.0, pooled_over + [span]
                span = 0
            assert r["curriculum_episodes"] == count, r["iteration"]
    # one iteration's episodes would make every span 1
    assert len(pooled_over) >= 10 and max(pooled_over) > 1, pooled_over


def test_time_limit_stops_with_a_checkpoint_and_resumes(cfg, tmp_path):
    said: list[str] = []
    row = train(override(cfg, max_minutes=1e-6), tmp_path, say=said.append)
    assert row["iteration"] == 1 and checkpoint.steps(tmp_path) == [1]
    assert said[-1].startswith("time limit of 1e-06 min: saved checkpoint at iteration 1")
    row = train(cfg, tmp_path, resume=True, say=quiet)
    assert row["iteration"] == ITERATIONS


def test_time_limit_after_compile_spares_the_first_iteration(cfg, tmp_path):
    """A sweep's clock starts after the compile: the same limit that stops a plain run at
    its first iteration (above) lets this one run its second, then stops it."""
    row = train(override(cfg, max_minutes=1e-6), tmp_path, say=quiet, time_after_compile=True)
    assert row["iteration"] == 2 and checkpoint.steps(tmp_path) == [2]


@pytest.mark.parametrize(
    "every_s, drawn_after", [(1e9, [1, ITERATIONS]), (0.0, list(range(1, ITERATIONS + 1)))]
)
def test_the_curve_is_drawn_at_the_first_checkpoint_the_last_and_once_an_interval(
    cfg, tmp_path, monkeypatch, every_s, drawn_after
):
    """curriculum.png costs ~0.4 s a draw: with a checkpoint at every iteration it is drawn
    at the first and at the last, and between them once CURVE_EVERY_S has passed."""
    real, drawn = logs.plot_curriculum, []

    def plot(run_dir, quantity, unit):
        drawn.append(len(logs.read_metrics(run_dir)))  # the rows it draws
        return real(run_dir, quantity, unit)

    monkeypatch.setattr(logs, "plot_curriculum", plot)
    monkeypatch.setattr(train_module, "CURVE_EVERY_S", every_s)
    train(override(cfg, checkpoint_every=1), tmp_path, say=quiet)
    assert drawn == drawn_after
    assert checkpoint.steps(tmp_path)[-1] == ITERATIONS and (tmp_path / logs.CURVE).exists()


@pytest.mark.parametrize(
    "row, until, learned",
    [
        ({"eval_mu1/success_rate": 0.9}, 0.9, True),  # at the rate counts
        ({"eval_mu1/success_rate": 0.89}, 0.9, False),
        ({"eval_mu1/success_rate": 1.0}, 0.0, False),  # 0: off
        ({"mu": 1.0}, 0.5, False),  # not evaluated this iteration
    ],
)
def test_learned_enough(row, until, learned):
    assert learned_enough(row, until) is learned


def test_until_success_stops_at_the_first_evaluation_that_reaches_it(cfg, tmp_path, monkeypatch):
    """The tiny policy succeeds nowhere, so the evaluation's success at mu = 1 is set by
    iteration: 0.25 at 2, 0.75 at 3. At until_success 0.5 the run stops at 3, saved."""
    real = Run.eval_row
    rates = {2: 0.25, 3: 0.75}

    def eval_row(self, state, batch=0):
        rate = rates.get(int(state.iteration), 0.0)
        return real(self, state, batch) | {"eval_mu1/success_rate": rate}

    monkeypatch.setattr(Run, "eval_row", eval_row)
    said: list[str] = []
    config = override(cfg, eval_every=1, checkpoint_every=10, until_success=0.5)
    row = train(config, tmp_path, say=said.append)
    assert row["iteration"] == 3 and checkpoint.steps(tmp_path) == [3]
    assert [r["iteration"] for r in logs.read_metrics(tmp_path)] == [1, 2, 3]
    assert said[-1].startswith("learned: 75% success at mu = 1 over 32 episodes (until 0.5)")
    # a stopping rule, not the run's shape: a resume may change it (here: off) and go on
    row = train(override(config, until_success=0.0), tmp_path, resume=True, say=quiet)
    assert row["iteration"] == ITERATIONS


def test_until_success_stops_only_when_more_episodes_confirm_the_rate(cfg, tmp_path, monkeypatch):
    """A batch that passes the bar by luck does not stop the run: at iteration 2 the first
    batch succeeds 75 % but the seven more (of 4 episodes each, CONFIRM_BATCHES) 25 %, pooled
    31 %; at 3 every batch 75 %. At until_success 0.5 the run goes on past 2, stops at 3."""
    real = Run.eval_row
    batches: dict[int, list[int]] = {}

    def eval_row(self, state, batch=0):
        it = int(state.iteration)
        batches.setdefault(it, []).append(batch)
        rate = 0.75 if it == 3 or (it == 2 and batch == 0) else 0.25
        return real(self, state, batch) | {"eval_mu1/success_rate": rate}

    monkeypatch.setattr(Run, "eval_row", eval_row)
    config = override(cfg, eval_every=1, checkpoint_every=10, until_success=0.5)
    row = train(config, tmp_path, say=quiet)
    assert row["iteration"] == 3 and row["eval_mu1/confirmed_success_rate"] == 0.75
    assert batches == {1: [0], 2: list(range(8)), 3: list(range(8))}
    second = logs.read_metrics(tmp_path)[1]
    assert second["eval_mu1/confirmed_success_rate"] == pytest.approx(0.3125)
    assert second["eval_mu1/confirmed_episodes"] == 8 * cfg.eval_envs == 32


def test_eval_command_writes_eval_json(run_a, capsys):
    from mjx_skills.cli import main

    assert main(["eval", str(run_a), "--episodes", "8", "--mu", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "checkpoint 6: success" in out and "over 8 episodes (deterministic policy)" in out
    result = json.loads((run_a / "eval.json").read_text())
    assert result["task"] == "locomotion" and result["checkpoint"] == 6
    assert result["episodes"] == 8 and result["mu"] == 0.5
    assert result["policy"] == "deterministic"
    assert result["curriculum_value"] == pytest.approx(1.5)  # m/s at mu = 0.5
    assert 0.0 <= result["success_rate"] <= 1.0
    assert 1 <= result["episode_length"] <= get_task("locomotion").episode_length
    (run_a / "eval.json").unlink()  # the run dir is shared with other tests

    assert main(["eval", str(run_a), "--episodes", "8", "--mu", "0.5", "--stochastic"]) == 0
    assert "(stochastic policy)" in capsys.readouterr().out
    sampled = json.loads((run_a / "eval_stochastic.json").read_text())
    assert sampled["policy"] == "stochastic" and not (run_a / "eval.json").exists()
    assert sampled["return"] != pytest.approx(result["return"])  # same starts, other actions
    (run_a / "eval_stochastic.json").unlink()


def test_one_batched_evaluation_equals_one_per_mu(run_a):
    """Training evaluates at the current mu and at mu = 1 in one batch (half the latency
    on a GPU); each group's means are those of an evaluation at its mu alone."""
    run, state, _ = load_run(run_a)
    evaluate = ppo.make_evaluator(run.env, run.networks, 8)
    key = jax.random.PRNGKey(3)
    both = jax.device_get(evaluate(state.params, state.normalizer, jnp.asarray([0.0, 1.0]), key))
    for i, mu in enumerate((0.0, 1.0)):
        alone = jax.device_get(evaluate(state.params, state.normalizer, jnp.float32(mu), key))
        assert set(alone) == set(both)
        for k, v in alone.items():
            assert both[k][i] == pytest.approx(float(v), rel=1e-5, abs=1e-6), (mu, k)
    assert both["return"][0] != pytest.approx(both["return"][1])  # the groups differ


@pytest.mark.parametrize(
    "args, words",
    [
        (["--mu", "2"], "mu must be in"),
        (["--episodes", "0"], "--episodes"),
        (["--seed", str(2**63)], "seed must be below"),  # PRNGKey overflowed: a traceback
    ],
)
def test_eval_bad_input(run_a, capsys, args, words):
    from mjx_skills.cli import main

    assert main(["eval", str(run_a), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err


def test_eval_of_a_missing_run(tmp_path, capsys):
    from mjx_skills.cli import main

    assert main(["eval", str(tmp_path / "nope")]) == 2
    assert "not a run dir" in capsys.readouterr().err


def test_ppo_improves_the_return(cfg, learning_runs):
    """~77k env steps per seed, 16 envs: the policy learns to stay up and to move towards
    the target speed. Per seed the gains are noisy (one seed's initial policy rarely falls),
    so the assertion is on the mean over three seeds. Measured on 2 CPU cores with the
    preset's learning rate: tracking +0.0011, reward +0.0055 per step; with a broken learner
    (learning_rate 1e-7 or 3e-6) +0.00009 / +0.0004, so both thresholds fail."""
    gains = learning_gains(cfg, learning_runs)
    assert gains["tracking"] > 0.0004, gains
    assert gains["reward"] > 0.0015, gains


def test_a_feature_held_constant_stays_small_when_it_first_changes():
    """An env-driven task observes its curriculum value, which sits still while mu = 0.
    Its first change (4 mm of platform) must reach the policy as a small input: with
    brax's std floor (1e-6) it arrived as ~650 and a CPU double jump's policy blew up."""
    from mjx_skills.brax_parts import running_statistics

    held, varied = jnp.full((64, 1), 0.05), jnp.linspace(-1.0, 1.0, 64)[:, None]
    batch = jnp.concatenate([held, varied], axis=1)  # [envs, features]
    update = jax.vmap(ppo.update_normalizer, in_axes=(None, 0), axis_name=ppo.AXIS)
    state = running_statistics.init_state(jax.ShapeDtypeStruct((2,), jnp.float32))
    for _ in range(20):
        state = jax.tree.map(lambda x: x[0], update(state, batch[None]))
    moved = running_statistics.normalize(jnp.asarray([0.054, 0.0]), state)
    assert abs(float(moved[0])) == pytest.approx(0.4, abs=0.01)  # 4 mm over the 1 cm floor
    assert float(state.std[1]) == pytest.approx(float(jnp.std(varied)), rel=1e-3)


# --- data parallel over 2 devices ----------------------------------------------------

DATA_PARALLEL = textwrap.dedent(
    """
    import json

    import jax
    import jax.numpy as jnp
    import numpy as np

    from mjx_skills import ppo
    from mjx_skills.config import PRESETS, override
    from mjx_skills.curricula import threshold
    from mjx_skills.train import Run

    devices = jax.devices()
    # 16 envs: 8 per device, 2 minibatches of 4; a curriculum window of 8 episodes
    cfg = override(PRESETS["tiny"], seed=3, curriculum_window=0.5)
    run = Run.build(cfg, devices)
    state = jax.device_get(run.initial_state())
    # Episodes end in the first iteration only on the first device's envs (8: the window),
    # so the second device advances mu only if the curriculum statistics are reduced
    # across devices.
    local = cfg.ppo.num_envs // len(devices)
    steps = np.zeros(cfg.ppo.num_envs, np.int32)
    steps[:local] = run.env.task.episode_length - 4
    state = state.replace(
        env_state=state.env_state.replace(steps=jnp.asarray(steps)),
        curriculum=threshold.init(threshold=-1e9, step=0.1),
    )
    state = ppo.shard_state(state, run.mesh)

    def shards(x):
        return [np.asarray(s.data) for s in x.addressable_shards]

    def replicated(tree):
        return all(
            all(s.tobytes() == shards(x)[0].tobytes() for s in shards(x))
            for x in jax.tree.leaves(tree)
        )

    mu, episodes = [], []
    for _ in range(3):
        state, metrics = run.iteration(state)
        mu.append([float(s) for s in shards(state.curriculum.mu)])
        episodes.append(float(metrics["episodes"]))
    obs = shards(state.env_state.obs)
    out = {
        "devices": len(devices),
        "mesh": int(run.mesh.size),
        "mu": mu,
        "episodes": episodes,
        "advances": [int(s) for s in shards(state.curriculum.advances)],
        "params": replicated(state.params),
        "opt_state": replicated(state.opt_state),
        "normalizer": replicated(state.normalizer),
        "curriculum": replicated(state.curriculum),
        "env_shards": [o.shape[0] for o in obs],
        "env_shards_differ": obs[0].tobytes() != obs[1].tobytes(),
    }
    print("RESULT " + json.dumps(out))
    """
)


def test_data_parallel_two_devices(tmp_path):
    script = tmp_path / "data_parallel.py"
    script.write_text(DATA_PARALLEL)
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    ).strip()
    done = subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        timeout=540,
        env=env,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    line = [s for s in done.stdout.splitlines() if s.startswith("RESULT ")]
    assert line, done.stdout[-3000:] + done.stderr[-3000:]
    out = json.loads(line[-1][len("RESULT ") :])
    assert out["devices"] == out["mesh"] == 2
    assert out["env_shards"] == [8, 8] and out["env_shards_differ"]
    assert out["episodes"][0] == 8  # the first device's 8 envs, summed over devices
    for shard_mu in out["mu"]:
        assert shard_mu[0] == shard_mu[1]  # every device holds the same mu ...
    assert out["mu"][0] == [pytest.approx(0.1), pytest.approx(0.1)]  # ... which advanced
    assert out["advances"][0] == out["advances"][1] >= 1
    for part in ("params", "opt_state", "normalizer", "curriculum"):
        assert out[part], f"{part} differs between the devices"


# --- SIGTERM and resume through the CLI ------------------------------------------------


def console_script() -> str:
    exe = shutil.which("mjx-skills") or os.path.join(os.path.dirname(sys.executable), "mjx-skills")
    assert os.path.exists(exe), "the mjx-skills console script is not installed"
    return exe


def wait_for_rows(proc, metrics, n: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if metrics.exists() and len(metrics.read_text().splitlines()) >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"training exited early with {proc.returncode}")
        time.sleep(0.2)
    pytest.fail(f"no {n} metrics rows within {timeout} s")


def test_sigterm_saves_and_resume_continues(tmp_path):
    exe = console_script()
    run_dir = tmp_path / "run"
    out_path, err_path = tmp_path / "out.txt", tmp_path / "err.txt"
    argv = [exe, "train", "locomotion", "--preset", "tiny", "--steps", "100000"]
    with open(out_path, "w") as out, open(err_path, "w") as err:
        proc = subprocess.Popen(
            [*argv, "--run-dir", str(run_dir), "--quiet"], stdout=out, stderr=err, cwd=tmp_path
        )
        try:
            wait_for_rows(proc, run_dir / logs.METRICS, 2, timeout=400)
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(timeout=240)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    text = out_path.read_text() + err_path.read_text()
    assert rc == 0, text[-3000:]
    assert "Traceback" not in text
    flat = " ".join(text.split())  # the console may wrap long lines
    found = re.search(r"SIGTERM: saved checkpoint at iteration (\d+)", flat)
    assert found, text[-3000:]
    stopped = int(found.group(1))
    assert stopped >= 2
    assert checkpoint.steps(run_dir)[-1] == stopped
    rows = logs.read_metrics(run_dir)
    assert [r["iteration"] for r in rows] == list(range(1, stopped + 1))

    batch = PRESETS["tiny"].ppo.env_steps_per_iteration
    done = subprocess.run(
        [exe, "train", "--resume", str(run_dir), "--steps", str((stopped + 2) * batch), "--quiet"],
        capture_output=True,
        text=True,
        timeout=400,
        cwd=tmp_path,
    )
    text = done.stdout + done.stderr
    assert done.returncode == 0, text[-3000:]
    assert "Traceback" not in text
    assert f"at iteration {stopped}" in " ".join(text.split()), text[-3000:]
    rows = logs.read_metrics(run_dir)
    assert [r["iteration"] for r in rows] == list(range(1, stopped + 3))
    assert checkpoint.steps(run_dir)[-1] == stopped + 2


def _scripted_evals(monkeypatch, scores: dict[int, tuple[float, float]]) -> None:
    """Run.eval_row returns these (success rate, return) at mu = 1 by iteration."""

    def eval_row(self, state):
        success, ret = scores[int(state.iteration)]
        m = {"success_rate": success, "return": ret, "episode_length": 1.0}
        return {f"{p}/{k}": v for p in ("eval", "eval_mu1") for k, v in m.items()}

    monkeypatch.setattr(Run, "eval_row", eval_row)


def _eval(success: float, ret: float, mu: float, window: float | None) -> dict:
    return {
        "eval_mu1/success_rate": success,
        "eval_mu1/return": ret,
        "mu": mu,
        "curriculum_return": window,
    }


def test_target_score_prefers_progress_until_the_target_succeeds():
    r_bar = 5.5
    # the collapsed running jump (skills.json): it stood still after its last advance
    held = _eval(0.0, -9.0, mu=0.70, window=5.5)
    collapsed = _eval(0.0, 0.4, mu=0.72, window=0.64)
    assert target_score(held, r_bar) == (0.0, 0.70, -9.0)
    assert target_score(collapsed, r_bar) == pytest.approx((0.0, 0.72 * 0.64 / 5.5, 0.4))
    assert target_score(held, r_bar) > target_score(collapsed, r_bar)
    # progress: above R_bar counts as R_bar; a negative window, or none yet, as 0
    assert target_score(_eval(0.0, 1.0, 0.5, 9.0), r_bar)[1] == 0.5
    assert target_score(_eval(0.0, 1.0, 0.5, -3.0), r_bar)[1] == 0.0
    assert target_score(_eval(0.0, 1.0, 0.5, None), r_bar)[1] == 0.0
    # once it succeeds at mu = 1: success, then the return there, then progress
    flip = _eval(1.0, 6.4, mu=0.6, window=2.2)
    later = _eval(1.0, 6.0, mu=1.0, window=2.8)
    assert target_score(flip, r_bar) > target_score(later, r_bar)
    assert target_score(_eval(0.01, -50.0, 0.0, 0.0), r_bar) > target_score(held, r_bar)
    assert target_score(_eval(float("nan"), 1.0, 0.5, 5.0), r_bar) is None


def test_best_score_reads_a_score_saved_before_progress(tmp_path, monkeypatch):
    saved = {"score": [0.0, 3.0]}
    monkeypatch.setattr(checkpoint, "latest_meta", lambda run_dir, folder: saved)
    assert best_score(tmp_path) == (0.0, 0.0, 3.0)  # any progress beats it
    saved["score"] = [0.5, -2.0]
    assert best_score(tmp_path) == (0.5, -2.0, 0.0)
    saved["score"] = [0.0, 0.7, -9.0]
    assert best_score(tmp_path) == (0.0, 0.7, -9.0)
    monkeypatch.setattr(checkpoint, "latest_meta", lambda run_dir, folder: None)
    assert best_score(tmp_path) is None


def test_best_checkpoint_is_the_highest_target_score_and_survives_resume(
    cfg, template, monkeypatch, tmp_path, capsys
):
    # success first, then return; a NaN score is never best; a resume remembers the best
    scores = {1: (0.0, 1.0), 2: (0.0, 3.0), 3: (0.5, -2.0), 4: (0.25, 50.0)}
    scores |= {5: (0.5, -3.0), 6: (float("nan"), 99.0)}
    _scripted_evals(monkeypatch, scores)
    every = dataclasses.replace(cfg, eval_every=1)
    run_dir = tmp_path / "run"
    train(every, run_dir, stop_after=4, say=quiet)
    assert checkpoint.steps(run_dir, checkpoint.BEST_DIR) == [3]
    train(every, run_dir, resume=True, say=quiet)
    assert checkpoint.steps(run_dir, checkpoint.BEST_DIR) == [3]
    best = checkpoint.restore_latest(run_dir, template, folder=checkpoint.BEST_DIR)
    # (success, return, progress): the tiny run's mu stays 0, so progress is 0 throughout
    assert best.meta["score"] == [0.5, -2.0, 0.0] and int(best.state.iteration) == 3
    assert checkpoint.steps(run_dir) == [2, 4, 6]  # the rolling ones are untouched

    scores[5] = (0.5, -1.0)  # the same run again, now beaten at 5 after the resume
    again = tmp_path / "again"
    train(every, again, stop_after=4, say=quiet)
    train(every, again, resume=True, say=quiet)
    assert checkpoint.steps(again, checkpoint.BEST_DIR) == [5]

    from mjx_skills.cli import main

    monkeypatch.undo()  # real evaluations from here (8 episodes: the evaluator compiled above)
    assert main(["eval", str(again), "--best", "--episodes", "8"]) == 0
    assert "best checkpoint 5: success" in capsys.readouterr().out
    result = json.loads((again / "eval_best.json").read_text())
    assert result["checkpoint"] == 5 and result["best"] is True
    shutil.rmtree(again / checkpoint.BEST_DIR)
    assert main(["eval", str(again), "--best", "--episodes", "8"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no checkpoint in" in err and "best" in err
