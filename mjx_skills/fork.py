"""Fork a run at its newest (or best) checkpoint into a new run dir, with the curriculum
moved to another mu, task options changed, the curriculum's retreat set (plain or patient)
and/or PPO or env settings changed, so two arms continue from the same policy and differ
only in what was changed (`mjx-skills train --resume NEW` then runs one). Staged training
(mjx_skills/stages.py) forks a run into itself this way as mu climbs;
`benchmarks/fork_run.py` is the command line.

`--resume` refuses a changed config, by design; probes that ask "what does this policy do
when the obstacle is suddenly higher, with contact cost A or B?" need exactly that change,
written into the copy's config.json and its checkpoint's meta. The fork keeps the source's
metrics.jsonl (its rows up to the checkpoint), drops its `best/` (scored under the old
settings) and older checkpoints, and leaves the source untouched. `--best` forks the
source's `best/` instead: the policy before a collapse (train.target_score), to try what
might have held it.

`--set` takes any ppo.* or env.* field that leaves the saved state's shapes as they are
(the noise cap, the entropy cost, the learning rate, the action scale; not the env count,
the network or the observations, which would need a new state). Under an adaptive rate
(ppo.desired_kl > 0) the rate is the optimizer's state, so the saved one carries on.

A patience or depth given starts the patient retreat afresh at the fork: no failing window
yet, the highest mu reached the mu it continues at (curricula/threshold.py,
with_patient_retreat); left out, the source's retreat carries on as it was.

A curriculum metric or threshold given goes into the saved curriculum state too (the
threshold is data the jitted rule reads); a new metric also starts an empty window, as
the episodes pooled so far were judged on another quantity. A window given (in units of
num_envs episodes) changes how many finished episodes each decision pools from the next
one on; those pooled so far stay (a lucky 128-episode window of a landed share near its
threshold passes often; four times as many halve its standard error). So does whether a
move of mu restarts the episodes in progress (`restart`).

A seed given draws the fork's sampling noise, minibatch order and resets afresh (its keys,
and the config's seed that the evals' keys come from), so two forks of one checkpoint
that differ only in the seed tell a setting's effect from one stream's luck.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import jax
import jax.numpy as jnp

from mjx_skills import checkpoint, logs, ppo
from mjx_skills.config import TrainConfig, override
from mjx_skills.curricula import threshold
from mjx_skills.train import Run, load_run_config


def fork(
    src: pathlib.Path,
    dst: pathlib.Path,
    mu: float | None,
    options: dict,
    retreat: float | None = None,
    best: bool = False,
    patience: int | None = None,
    depth: int | None = None,
    settings: dict | None = None,
    metric: str | None = None,
    r_bar: float | None = None,
    window: float | None = None,
    seed: int | None = None,
    restart: bool | None = None,
) -> dict:
    """Write DST and return what it starts from: iteration, mu before and after, options."""
    if mu is not None and not 0.0 <= mu <= 1.0:
        raise ValueError(f"--mu must be in [0, 1], got {mu}")
    config = load_run_config(src)
    run = Run.build(config, task_defaults=False)  # the source's config, to read its checkpoint
    restored = checkpoint.restore_latest(
        src,
        run.initial_state(),
        expect=run.checkpoint_identity(),
        absent_as=run.identity_defaults(),
        folder=checkpoint.BEST_DIR if best else checkpoint.CHECKPOINT_DIR,
    )
    state, old_mu = restored.state, float(jnp.mean(restored.state.curriculum.mu))
    if mu is not None:
        curriculum = state.curriculum.replace(mu=jnp.full_like(state.curriculum.mu, mu))
        state = state.replace(curriculum=curriculum)
    settings = settings or {}
    new_config = forked_config(
        config,
        options,
        settings,
        curriculum_retreat=retreat,
        curriculum_retreat_patience=patience,  # None keeps the source's
        curriculum_retreat_depth=depth,
        curriculum_metric=metric,
        curriculum_threshold=r_bar,
        curriculum_window=window,
        curriculum_restart=restart,
        seed=seed,
    )
    new_options = new_config.task_options
    new_retreat = patience is not None or depth is not None  # a patient one, started afresh
    new_run = Run.build(new_config, task_defaults=False)  # validates the changes, and only them
    if seed is not None:
        state = _reseeded(state, seed, restored.step)
    if settings and not checkpoint.same_shapes(state, new_run.initial_state()):
        names = ", ".join(settings)
        raise ValueError(f"--set {names} changes the training state's shapes; a fork keeps them")
    if new_retreat:
        c = new_run.config
        patient = threshold.with_patient_retreat(
            state.curriculum, c.curriculum_retreat_patience, c.curriculum_retreat_depth
        )
        state = state.replace(curriculum=patient)
    state = state.replace(curriculum=_judging(state.curriculum, config, new_run.config))

    dst.mkdir(parents=True)
    (dst / logs.CONFIG).write_text(json.dumps(new_run.config.to_dict(), indent=2) + "\n")
    rows = [r for r in logs.read_metrics(src) if r.get("iteration", 0) <= restored.step]
    (dst / logs.METRICS).write_text("".join(json.dumps(r) + "\n" for r in rows))
    meta = new_run.checkpoint_meta(restored.step, restored.meta.get("wall_s", 0.0))
    checkpoint.save(dst, restored.step, state, meta, keep=1)  # best/'s score stays behind
    return {
        "source": str(src / checkpoint.BEST_DIR) if best else str(src),
        "iteration": restored.step,
        "mu_before": old_mu,
        "mu_after": old_mu if mu is None else mu,
        "task_options": dict(new_options),
        "curriculum_retreat": new_run.config.curriculum_retreat,
        "curriculum_retreat_patience": new_run.config.curriculum_retreat_patience,
        "curriculum_retreat_depth": new_run.config.curriculum_retreat_depth,
        "settings": settings,
        "curriculum_metric": new_run.config.judged_metric(),
        "curriculum_threshold": new_run.config.curriculum_r_bar(),
        "curriculum_min_episodes": new_run.config.curriculum_min_episodes(),
        "curriculum_restart": new_run.config.curriculum_restart,
        "seed": new_run.config.seed,
    }


def forked_config(config: TrainConfig, options: dict, settings: dict, **fields) -> TrainConfig:
    """`config` as a fork changes it: the task options merged over the source's, the
    top-level `fields` given (None keeps the source's), then the ppo.* / env.* settings.
    The one place this lives: mjx_skills/stages.py checks a recipe's stages with it."""
    if not all(name.startswith(("ppo.", "env.")) for name in settings):
        raise ValueError(f"--set takes ppo.* and env.* fields, got {', '.join(settings)}")
    new_options = tuple(sorted((dict(config.task_options) | options).items()))
    new = override(config, task_options=new_options, **fields, **settings)
    metric, r_bar = fields.get("curriculum_metric"), fields.get("curriculum_threshold")
    if metric not in (None, config.judged_metric()) and r_bar is None:
        # the source's threshold judged another quantity: the new metric's own is needed
        # (the task's, where it is the task's metric; validation asks for one otherwise)
        new = dataclasses.replace(new, curriculum_threshold=None)
    return new


def _reseeded(state: ppo.TrainState, seed: int, step: int) -> ppo.TrainState:
    """The state with fresh keys from `seed`: the training loop's (sampling, minibatches)
    and each env's (its resets' start states), so no stream of the source carries on."""
    train_key, env_key = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), step))
    env_keys = jax.random.split(env_key, state.env_state.key.shape[0])
    return state.replace(key=train_key, env_state=state.env_state.replace(key=env_keys))


def _judging(curriculum, old, new):
    """The curriculum state judging as the new config says: its threshold, and an empty
    window where the metric changed."""
    curriculum = curriculum.replace(threshold=jnp.float32(new.curriculum_r_bar()))
    if new.judged_metric() == old.judged_metric():
        return curriculum
    return curriculum.replace(last_mean_return=jnp.float32(jnp.nan), last_episodes=jnp.float32(0))
