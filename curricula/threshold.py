"""The paper's threshold rule: mu grows by a step when the episodic return passes R_bar.

The state is a pytree carried in the training state, updated inside the jitted iteration
from the episodes that finished in it, and checkpointed with everything else. `mu` may be
a scalar (the paper) or one value per env: `advance` broadcasts either way.

The return compared with R_bar is the mean over a window of finished episodes (at least
`min_episodes` of them, pooled over iterations), not over one iteration's. Envs start in
phase, so the episodes that end in one iteration are no sample of the policy: those that
fall end together early, those that survive end together at the time limit. On one
iteration's episodes the rule advanced a 15-min H200 running jump (8192 envs, R_bar 6.0)
41 times, each on an iteration of survivors whose mean passed 6.0 (the falls had ended in
the iterations before), while the mean over all its episodes was 5.2-5.8 and fell as the
obstacle grew, until at 0.32 m the policy gave up running (benchmarks/results/skills.json,
running_jump). Only episodes begun at the current mu count (`ppo.counted_episodes`), so
after an advance a window fills once the envs have restarted and finished an episode.
Each task declares its window (`CurriculumSpec.window`, in units of num_envs); the flips
decide per iteration (tasks/rotation.py says why).

Optionally (`retreat_below`, the paper has none) a window whose mean falls below a lower
threshold steps mu back down by a step, as legged_gym's terrain levels demote robots that
fail: a policy that collapses at a height it cannot hold (two 15-min H200 running jumps
gave up running at 0.27 and 0.32 m and never recovered) meets lower obstacles again.
Plain, it steps down on every window below it, which can undo the whole curriculum: on the
CPU it brought a stopped and a parked running-jump policy back to running only after mu
had fallen to no obstacle at all (benchmarks/results/NOTES.md). A patient retreat
(`RetreatState`, set up by `init`) steps down only after `patience` failing windows in a
row, and never more than `depth` steps below the highest mu reached.

What the rule averages is the return unless the task or a run names another per-episode
quantity (`CurriculumSpec.judged`, `TrainConfig.curriculum_metric`: the success, which the
running jump judges since a clean jump's return falls as the obstacle grows, or a task's
episode stat such as the wall backflip's landed_flip, summed by `ppo.judged_sum`);
`return_sum` and R_bar below are then that quantity's sum and threshold.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class RetreatState:
    """The patient retreat's rule and memory. Only runs that ask for one carry it (in a
    `PatientCurriculumState`), so the state of every other run stays as it was and their
    older checkpoints restore (a field of None would change the saved tree)."""

    patience: jax.Array  # int32: failing windows in a row that step mu down
    depth: jax.Array  # steps below the highest mu reached that mu may fall (inf: to 0)
    failed_windows: jax.Array  # int32: failing windows in a row so far
    peak_mu: jax.Array  # the highest mu reached; like mu, () or [num_envs]


@struct.dataclass
class CurriculumState:
    mu: jax.Array  # task parameter in [0, 1]; () or [num_envs]
    step: jax.Array  # how much mu grows per advance
    threshold: jax.Array  # R_bar: mean episodic return that earns an advance
    advances: jax.Array  # int32, how many times mu has grown
    # The window (names kept from when it was one iteration, so older checkpoints restore):
    last_mean_return: jax.Array  # mean return of the window, NaN before any episode
    last_episodes: jax.Array  # episodes in the window; 0 again after each decision


@struct.dataclass
class PatientCurriculumState(CurriculumState):
    """The rule's state with a patient retreat."""

    retreat: RetreatState


def patient_retreat(state: CurriculumState) -> RetreatState | None:
    """The state's patient retreat; None for the paper's rule or the plain retreat."""
    return state.retreat if isinstance(state, PatientCurriculumState) else None


def init(
    threshold: float,
    step: float,
    mu: float = 0.0,
    retreat_patience: int | None = None,
    retreat_depth: int | None = None,
) -> CurriculumState:
    """The rule's state at `mu`; with `retreat_patience` or `retreat_depth` given, that of a
    patient retreat (patience 1 and no depth limit, if one is left out)."""
    if not 0.0 <= mu <= 1.0:
        raise ValueError(f"curriculum mu must be in [0, 1], got {mu}")
    if not step > 0.0:
        raise ValueError(f"curriculum step must be > 0, got {step}")
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    state = CurriculumState(
        mu=f32(mu),
        step=f32(step),
        threshold=f32(threshold),
        advances=jnp.zeros((), jnp.int32),
        last_mean_return=f32(jnp.nan),
        last_episodes=f32(0.0),
    )
    if retreat_patience is None and retreat_depth is None:
        return state
    return with_patient_retreat(state, retreat_patience, retreat_depth)


def with_patient_retreat(
    state: CurriculumState, patience: int | None, depth: int | None
) -> PatientCurriculumState:
    """`state` (of any kind) with a new patient retreat (patience 1 and no depth limit, if
    one is left out): its mu and window kept, no failing window yet and the peak at the
    current mu, as a run started there has them (`init`; and a fork of a run into an arm
    that retreats patiently: benchmarks/fork_run.py)."""
    if patience is not None and not patience >= 1:
        raise ValueError(f"retreat patience must be >= 1, got {patience}")
    if depth is not None and not depth >= 1:
        raise ValueError(f"retreat depth must be >= 1, got {depth}")
    retreat = RetreatState(
        patience=jnp.asarray(1 if patience is None else patience, jnp.int32),
        depth=jnp.asarray(jnp.inf if depth is None else depth, jnp.float32),
        failed_windows=jnp.zeros((), jnp.int32),
        peak_mu=jnp.asarray(state.mu, jnp.float32),
    )
    plain = {f.name: getattr(state, f.name) for f in dataclasses.fields(CurriculumState)}
    return PatientCurriculumState(**plain, retreat=retreat)


# A step that ends this close to 1 lands on it. float32 sums of a step fall short: fifty
# steps of 0.02 reach 0.999997, where the wall backflip still pushed 1.3e-4 N and so
# counted none of its unaided landings as successes (its success asks for no help at all).
ON_TOP = 1e-4


def advance(
    state: CurriculumState,
    return_sum: jax.Array,
    episodes: jax.Array,
    min_episodes: float | jax.Array = 1.0,
    retreat_below: float | None = None,
) -> CurriculumState:
    """Add this iteration's finished episodes to the window; once it holds `min_episodes`,
    apply the threshold rule to its mean return and start a new window: above R_bar mu
    grows by a step; below `retreat_below` (if given) it shrinks by one, at once or, with
    the state's patient retreat, after that many such windows in a row and down to its
    floor.

    `return_sum` and `episodes` are totals over all devices (psum them first), so every
    device takes the same decision. `min_episodes` <= 1 decides on every iteration that
    finished an episode. With no finished episode nothing changes.
    """
    pooled = jnp.where(state.last_episodes > 0, state.last_mean_return * state.last_episodes, 0.0)
    pooled = pooled + jnp.where(episodes > 0, return_sum, 0.0)
    count = state.last_episodes + episodes
    mean_return = jnp.where(count > 0, pooled / jnp.maximum(count, 1.0), jnp.nan)
    decide = (episodes > 0) & (count >= min_episodes)
    passed = decide & (mean_return > state.threshold) & jnp.any(state.mu < 1.0)
    stepped = state.mu + state.step
    mu = jnp.where(passed, jnp.where(stepped >= 1.0 - ON_TOP, 1.0, stepped), state.mu)
    retreat = patient_retreat(state)
    if retreat_below is not None:  # static: the paper's rule compiles without it
        failed = decide & (mean_return < retreat_below)
        if retreat is None:  # the plain retreat: every failing window, down to 0
            mu = _step_down(mu, state.step, failed, floor=0.0)
        else:
            mu, retreat = _patient_retreat(retreat, mu, state.step, decide, failed)
    state = state.replace(
        mu=mu,
        advances=state.advances + passed.astype(jnp.int32),
        last_mean_return=jnp.where(count > 0, mean_return, state.last_mean_return),
        last_episodes=jnp.where(decide, 0.0, count).astype(jnp.float32),
    )
    if retreat is None:
        return state
    return state.replace(retreat=retreat.replace(peak_mu=jnp.maximum(retreat.peak_mu, mu)))


def _patient_retreat(
    r: RetreatState, mu: jax.Array, step: jax.Array, decide: jax.Array, failed: jax.Array
) -> tuple[jax.Array, RetreatState]:
    """mu one step down once `r.patience` windows in a row failed, but not below the floor
    `r.depth` steps under the peak, and the streak's count."""
    streak = jnp.where(decide, jnp.where(failed, r.failed_windows + 1, 0), r.failed_windows)
    down = failed & (streak >= r.patience)
    floor = jnp.maximum(0.0, r.peak_mu - r.depth * step)
    mu = _step_down(mu, step, down, floor)
    return mu, r.replace(failed_windows=jnp.where(down, 0, streak).astype(jnp.int32))


def _step_down(mu: jax.Array, step: jax.Array, down: jax.Array, floor) -> jax.Array:
    """mu one step lower where `down`, but not under `floor` (a mu already under it stays)."""
    return jnp.where(down, jnp.maximum(mu - step, jnp.minimum(floor, mu)), mu)
