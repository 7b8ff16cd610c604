"""The host loop: build a run, call the jitted iteration, evaluate, log, checkpoint.

Everything per step happens inside `ppo.make_iteration`; this module only orchestrates
between iterations. SIGINT and SIGTERM stop the run at the next iteration boundary with a
final checkpoint, so Ctrl-C never loses more than the iteration in flight. Each
evaluation that beats the best score so far (`target_score`) also saves the state to `best/`.
The evaluator is compiled on a worker thread while the first iterations run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import pathlib
import shutil
import signal
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from mjx_skills import checkpoint, logs, ppo
from mjx_skills.config import SAVED_BEFORE, TrainConfig, with_task_defaults
from mjx_skills.curricula import threshold
from mjx_skills.env import Env
from mjx_skills.tasks import get_task


class RunDirError(Exception):
    """The run dir cannot be used as asked (exists, missing, unwritable)."""


@dataclasses.dataclass
class Run:
    """Everything built once for a config: env, networks, compiled functions."""

    config: TrainConfig
    env: Env
    networks: object
    optimizer: object
    mesh: object
    iteration: Callable
    evaluate: Callable

    @classmethod
    def build(cls, config: TrainConfig, devices=None, task_defaults: bool = True) -> Run:
        """The run of `config`, with the task's defaults written in (`task_defaults`), so
        its checkpoints and config.json name the values used. A saved run's config already
        names them: built from it (resume, fork, eval) with `task_defaults=False`, a
        default added since does not change what it trained with (a running jump saved
        uncapped stays uncapped, not refused as another run for the cap it never had)."""
        if task_defaults:
            config = with_task_defaults(config)
        devices = tuple(devices if devices is not None else jax.local_devices())
        config.validate(len(devices))
        parts = _build(
            config.task,
            config.task_options,
            config.ppo,
            config.env,
            config.eval_envs,
            config.curriculum_min_episodes(),
            config.curriculum_retreat,
            config.judged_metric(),  # a saved config built as saved may name none
            config.curriculum_restart,
            devices,
        )
        return cls(config, *parts)

    def initial_state(self) -> ppo.TrainState:
        c, spec = self.config, self.env.task.curriculum
        curriculum = threshold.init(
            c.curriculum_r_bar(),
            spec.step if c.curriculum_step is None else c.curriculum_step,
            c.mu_init,
            c.curriculum_retreat_patience,
            c.curriculum_retreat_depth,
        )
        state = ppo.init_train_state(
            self.env, self.networks, self.optimizer, c.ppo, curriculum, jax.random.PRNGKey(c.seed)
        )
        return ppo.shard_state(state, self.mesh)

    def checkpoint_identity(self) -> dict:
        """Meta fields a checkpoint must match to be resumed by this run."""
        return {"task": self.config.task, "config": _structural(self.config)}

    def checkpoint_meta(self, it: int, wall_s: float) -> dict:
        """A rolling checkpoint's meta: the identity and how far the run had got."""
        steps = it * self.config.ppo.env_steps_per_iteration
        return self.checkpoint_identity() | {"iteration": it, "env_steps": steps, "wall_s": wall_s}

    def identity_defaults(self) -> dict:
        """What a field missing from an older checkpoint's identity stands for: the
        behaviour the run had before the field existed, its default (ppo.desired_kl = 0, a
        fixed rate, for runs saved before it came) or, where the default now defers to the
        task, what it was then (`SAVED_BEFORE`: the curriculum judged the return)."""
        return {"config": _structural(TrainConfig(task=self.config.task, **SAVED_BEFORE))}

    def _eval_args(self, state: ppo.TrainState, batch: int = 0) -> tuple:
        """The evaluator's arguments for `state`: params, normaliser, the current mu and
        mu = 1 (one batched call), and a key of the iteration (and of `batch`, for more
        episodes of the same state)."""
        key = jax.random.fold_in(jax.random.PRNGKey(self.config.seed + 1), state.iteration)
        key = jax.random.fold_in(key, batch) if batch else key
        mus = jnp.stack([jnp.mean(state.curriculum.mu), jnp.float32(1.0)])
        return state.params, state.normalizer, mus, key

    def evaluator_warmup(self, state: ppo.TrainState) -> Callable[[], object]:
        """A call that compiles the evaluator for `state`. Run on a worker thread at the
        start, it compiles while the first iterations run, not at the first evaluation
        (16 s on an H100 for a flip, 5 % of its 5-minute run); that evaluation finds the
        executable in JAX's cache. It only compiles: an evaluation executed on the worker
        beside the iteration deadlocked XLA's CPU client (a resumed running-jump run on 2
        cores hung at its first iteration, every thread idle). Traced and lowered here, on
        the calling thread, before the iteration donates the state's buffers."""
        return self.evaluate.lower(*self._eval_args(state)).compile

    def iteration_warmup(self, state: ppo.TrainState) -> Callable[[], object]:
        """A call that compiles this run's iteration for states shaped as `state`, lowered
        here on the calling thread (as evaluator_warmup): a staged run compiles the next
        stage's this way on the worker while the current stage trains, so the fork into it
        finds the executable in JAX's cache instead of compiling (36-45 s a fork on an H100
        for the wall backflip, three times a run: host_overhead_wall_backflip_h100.json)."""
        return self.iteration.lower(state).compile

    def eval_row(self, state: ppo.TrainState, batch: int = 0) -> dict:
        m = jax.device_get(self.evaluate(*self._eval_args(state, batch)))
        return {
            f"{prefix}/{k}": float(v[i])
            for i, prefix in enumerate(("eval", "eval_mu1"))
            for k, v in m.items()
        }

    def confirmed_success(self, state: ppo.TrainState, first_rate: float) -> dict:
        """Success at mu = 1 pooled over the evaluation that gave `first_rate` and more
        batches of other starts, to CONFIRM_EPISODES (at most CONFIRM_BATCHES batches in
        all): the rate that until_success stops on. One batch is noisy near the bar: a stop
        at 0.8 on 128 episodes (80.5 %) had 75.1 % over 1000 (skills.json, wall_backflip
        first_part)."""
        n = self.config.eval_envs
        batches = min(CONFIRM_BATCHES, math.ceil(CONFIRM_EPISODES / n))
        rates = [first_rate]
        rates += [self.eval_row(state, b)["eval_mu1/success_rate"] for b in range(1, batches)]
        return {
            "eval_mu1/confirmed_success_rate": sum(rates) / len(rates),
            "eval_mu1/confirmed_episodes": n * len(rates),
        }


@functools.lru_cache(maxsize=8)
def _build(
    task: str,
    options: tuple,
    ppo_cfg: ppo.PPOConfig,
    env_cfg,
    eval_envs: int,
    curriculum_min_episodes: float,
    curriculum_retreat: float | None,
    curriculum_metric: str,
    curriculum_restart: bool,
    devices: tuple,
):
    """Env, networks and compiled functions, shared by runs of the same shape (a resumed
    run in the same process reuses the compiled iteration)."""
    env = Env(get_task(task, dict(options)), env_cfg)
    networks = ppo.make_networks(env, ppo_cfg)
    optimizer = ppo.make_optimizer(ppo_cfg)
    mesh = ppo.make_mesh(list(devices))
    iteration = ppo.make_iteration(
        env,
        networks,
        optimizer,
        ppo_cfg,
        mesh,
        curriculum_min_episodes,
        curriculum_retreat,
        curriculum_metric,
        curriculum_restart,
    )
    evaluate = ppo.make_evaluator(env, networks, eval_envs)
    return env, networks, optimizer, mesh, iteration, evaluate


def _structural(config: TrainConfig) -> dict:
    """The config fields that shape the training state (others may change on resume)."""
    d = config.to_dict()
    for k in (
        "total_steps",
        "eval_every",
        "checkpoint_every",
        "checkpoint_minutes",
        "max_minutes",
        "until_success",
        "keep_checkpoints",
        "eval_envs",
    ):
        d.pop(k)
    return d


def prepare_dir(path: pathlib.Path) -> None:
    """Create `path` if needed and check that files can be written there, up front."""
    probe = path / ".write-test"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe.write_text("ok")
        probe.unlink()
    except OSError as e:
        raise RunDirError(f"cannot write to {path}: {e.strerror or e}") from None


def prepare_run_dir(run_dir: pathlib.Path, config: TrainConfig) -> None:
    """Create a new run dir and write config.json; refuse one that holds a run."""
    if checkpoint.steps(run_dir) or (run_dir / logs.METRICS).exists():
        raise RunDirError(f"{run_dir} already holds a run; pass --resume {run_dir} to continue it")
    created = not run_dir.exists()
    prepare_dir(run_dir)
    try:
        (run_dir / logs.CONFIG).write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    except OSError as e:
        if created:
            shutil.rmtree(run_dir, ignore_errors=True)
        raise RunDirError(f"cannot write to {run_dir}: {e.strerror or e}") from None


def load_run_config(run_dir: pathlib.Path) -> TrainConfig:
    path = run_dir / logs.CONFIG
    if not path.is_file():
        raise RunDirError(f"{run_dir} is not a run dir (no {logs.CONFIG})")
    try:
        return TrainConfig.from_dict(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError, TypeError, ValueError) as e:
        raise RunDirError(f"{path} is unreadable: {e}") from None


@contextlib.contextmanager
def stop_on_signals():
    """Turn SIGINT/SIGTERM into a flag the loop checks between iterations."""
    flag = {"stop": None}

    def handler(signum, _frame):
        flag["stop"] = signal.Signals(signum).name

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _open_log(run_dir: pathlib.Path, keep_until: int | None = None) -> logs.RunLog:
    try:
        return logs.RunLog(run_dir, keep_until=keep_until)
    except OSError as e:
        raise RunDirError(f"cannot write the logs in {run_dir}: {e.strerror or e}") from None


def metrics_row(metrics: dict) -> dict:
    """Per-episode means (None when no episode finished) and the loss/reward terms."""
    eps = float(metrics["episodes"])

    def per_episode(k: str) -> float | None:
        return float(metrics[k]) / eps if eps else None

    return {
        "episodes": eps,
        "episode_return": per_episode("return_sum"),
        "success_rate": per_episode("success_sum"),
        "episode_length": per_episode("length_sum"),
        "terminated": float(metrics["terminated"]),
        "diverged": float(metrics["diverged"]),
        "step_reward": float(metrics["step_reward"]),
        "step_reward_min": float(metrics["step_reward_min"]),
        **{f"episode/{k[9:]}": per_episode(k) for k in metrics if k.startswith("stat_sum/")},
        **{k: float(v) for k, v in metrics.items() if "/" in k and not k.startswith("stat_sum/")},
    }


def window_key(metric: str = "return") -> str:
    """The metrics.jsonl field of the rule's window mean when it judges `metric`."""
    return f"curriculum_{metric}"


def curriculum_progress(row: dict, r_bar: float, metric: str = "return") -> float:
    """How far the policy has carried the curriculum: mu, scaled by how close the rule's
    window mean (of its metric) at that mu is to its threshold (0 below 0, 1 at or above
    it). A policy that collapses after its last advance keeps its mu but not its return,
    so this falls."""
    window = row.get(window_key(metric))
    if window is None or not math.isfinite(window) or r_bar <= 0.0:
        return 0.0
    return row["mu"] * min(1.0, max(0.0, window / r_bar))


def target_score(
    row: dict, r_bar: float, metric: str = "return"
) -> tuple[float, float, float] | None:
    """How good the policy is, from an evaluation row, as a tuple compared in order (None:
    not a number): the success rate at mu = 1 first; then, among policies that succeed
    there, the return at mu = 1, and among those that never do, the curriculum progress
    (then that return). By the return at mu = 1 alone, the best of a running jump that
    collapsed was a policy standing still after the collapse (skills.json, running_jump
    `best`); by progress it is the last one that held its height."""
    score = _ordered(
        row["eval_mu1/success_rate"],
        row["eval_mu1/return"],
        curriculum_progress(row, r_bar, metric),
    )
    return score if all(math.isfinite(v) for v in score) else None


def learned_enough(row: dict, until_success: float) -> bool:
    """Whether an evaluated row's success at mu = 1 reaches `until_success` (0: never). A
    row without an evaluation never counts; one where the curriculum still sits below 1
    can, as the evaluation runs at the target itself."""
    rate = row.get("eval_mu1/success_rate")
    return bool(until_success) and rate is not None and rate >= until_success


def _ordered(success: float, ret: float, progress: float) -> tuple[float, float, float]:
    """The score tuple: a policy that succeeds at mu = 1 is next ranked by its return
    there, one that never does by its curriculum progress."""
    return (success, ret, progress) if success > 0.0 else (success, progress, ret)


def best_score(run_dir: pathlib.Path) -> tuple[float, ...] | None:
    """The score of the run's best checkpoint (None: it has none). One saved before the
    score had its progress (success, return) counts as progress 0."""
    meta = checkpoint.latest_meta(run_dir, checkpoint.BEST_DIR)
    if not meta or "score" not in meta:
        return None
    score = tuple(meta["score"])
    return _ordered(*score, 0.0) if len(score) == 2 else score


def _start(
    run: Run, run_dir: pathlib.Path, resume: bool, say: Callable[[str], None]
) -> tuple[ppo.TrainState, logs.RunLog, float]:
    """The state to train from, the open log and the wall time already spent: a new run
    dir, or the newest readable checkpoint in `run_dir` (damaged newer ones set aside)."""
    state = run.initial_state()
    if not resume:
        prepare_run_dir(run_dir, run.config)
        return state, _open_log(run_dir), 0.0
    prepare_dir(run_dir)  # a read-only run dir is reported now, not at the first write
    restored = checkpoint.restore_latest(
        run_dir, state, expect=run.checkpoint_identity(), absent_as=run.identity_defaults()
    )
    for line, step in zip(restored.skipped, restored.skipped_steps, strict=True):
        moved = checkpoint.set_aside(run_dir, step)
        say(f"skipping checkpoint {line}; moved to {moved.name}")
    say(f"resumed {run_dir} at iteration {restored.step}")
    return (
        ppo.shard_state(restored.state, run.mesh),
        _open_log(run_dir, keep_until=restored.step),
        float(restored.meta.get("wall_s", 0.0)),
    )


# curriculum.png is redrawn with a rolling checkpoint at most this often (and at the end):
# a draw reads the whole log, 0.4-1.1 s for 100-3000 rows on a 2-core CPU
# (host_overhead_cpu.json), and at 128 envs (~0.1 s an iteration on a GPU) with a
# checkpoint every 50 iterations that was 5-15 % of a run's wall time
CURVE_EVERY_S = 60.0
# until_success's stop is judged on this many episodes at mu = 1, in at most so many batches
CONFIRM_EPISODES = 512
CONFIRM_BATCHES = 8


def _save(
    run: Run,
    run_dir: pathlib.Path,
    it: int,
    state,
    wall_s: float,
    best: dict | None = None,
    curve: bool = True,
) -> None:
    """A rolling checkpoint (and, with `curve`, the curriculum plot), or (`best`: its score
    and mu, kept in the meta) the new best one. A failed write keeps what was saved before."""
    meta = run.checkpoint_meta(it, wall_s)
    try:
        if best is None:
            checkpoint.save(run_dir, it, state, meta, keep=run.config.keep_checkpoints)
            if curve:
                spec = run.env.task.curriculum
                logs.plot_curriculum(run_dir, spec.quantity, spec.unit)
        else:
            old = run_dir / checkpoint.BEST_DIR / str(it)
            if old.exists():  # from a run killed after it (the resume passed it again)
                shutil.rmtree(old)
            checkpoint.save(run_dir, it, state, meta | best, keep=1, folder=checkpoint.BEST_DIR)
    except OSError as e:  # disk full, read-only, removed
        saved = checkpoint.steps(run_dir)
        last = f"the last good checkpoint is {saved[-1]}" if saved else "no checkpoint saved"
        raise RunDirError(
            f"cannot write checkpoint {it} to {run_dir}: {e.strerror or e}; {last}"
        ) from None


def curriculum_values(spec) -> Callable[[float], dict[str, float]]:
    """mu -> the curriculum value in task units (`value`) and the further values the task
    declares (`also`, e.g. assist_force_N), as floats, remembered per mu. The tasks write
    these in jnp, for jit, so each call is an eager dispatch and sync per operation (the
    wall backflip's cost 1.3-2.1 ms an iteration on a 2-core CPU, more on a GPU); mu moves only
    at an advance, so each of its values is computed once."""

    @functools.lru_cache(maxsize=256)
    def remembered(mu: float) -> tuple[tuple[str, float], ...]:
        fns = {"value": spec.value, **spec.also}
        return tuple((k, float(f(mu))) for k, f in fns.items())

    return lambda mu: dict(remembered(mu))


def curriculum_row(
    spec,
    curriculum: threshold.CurriculumState,
    metric: str = "return",
    values: Callable[[float], dict[str, float]] | None = None,
) -> dict:
    """mu, the curriculum value in task units (also under its quantity's name, e.g.
    target_speed, and any further values the task declares), the rule's window (the mean
    of the `metric` it judges, as `window_key(metric)`) and, with a patient retreat, its
    streak of failing windows and the peak mu. `values`: `curriculum_values(spec)`, built
    once by a caller that asks every iteration."""
    mu = float(np.mean(curriculum.mu))
    also = (values or curriculum_values(spec))(mu)
    value = also.pop("value")
    window = float(curriculum.last_mean_return)  # what the rule compares with its threshold
    row = {
        "mu": mu,
        "curriculum_value": value,
        spec.quantity.replace(" ", "_"): value,
        **also,
        window_key(metric): window if math.isfinite(window) else None,
        "curriculum_episodes": float(curriculum.last_episodes),
    }
    r = threshold.patient_retreat(curriculum)
    if r is not None:
        row |= {
            "retreat_failed_windows": int(r.failed_windows),
            "peak_mu": float(np.mean(r.peak_mu)),
        }
    return row


def train(
    config: TrainConfig,
    run_dir: pathlib.Path,
    resume: bool = False,
    devices=None,
    reporter: Callable[[dict], None] | None = None,
    say: Callable[[str], None] = print,
    stop_after: int | None = None,
    until_mu: float | None = None,
    saved: bool = False,
    time_after_compile: bool = False,
    then: Callable[[TrainConfig], TrainConfig] | None = None,
) -> dict:
    """Train (or continue) a run in `run_dir`. Returns the last metrics row.

    `saved`: `config` is the run dir's own (load_run_config, as `--resume` reads it), so it
    is built as saved (`Run.build`'s `task_defaults=False`); a config built afresh (a
    preset) gets the task's defaults, resumed or not.

    `reporter` is called with each row (the CLI's progress display). `stop_after` ends
    the run after that many iterations of this call, with a checkpoint (for tests).
    `until_mu` ends it, with a checkpoint, after the first iteration that leaves the
    curriculum at or above that mu (the rule's tolerance, threshold.ON_TOP): where a
    staged run (mjx_skills/stages.py) changes its settings; the row returned then says
    `reached_until_mu` (a signal or the time limit in that iteration stops it instead).
    config.until_success ends it, with a checkpoint, after an evaluation that succeeds that
    often at mu = 1. `time_after_compile` starts config.max_minutes' clock after this
    call's first iteration (its compile): a sweep's cells then get the same training time
    whichever of them paid for a cold compile cache. `then` maps this run's config to the
    one it is forked into at `until_mu` (a stage's changes): that run is built here and,
    after this call's first iteration, its iteration compiled on the worker while this one
    trains (Run.iteration_warmup). A stop before that compile ends waits for it.
    """
    run_dir = pathlib.Path(run_dir)
    run = Run.build(config, devices, task_defaults=not saved)
    config = run.config  # with the task's defaults written in
    state, log, wall_offset = _start(run, run_dir, resume, say)
    spec = run.env.task.curriculum
    start = it = int(state.iteration)
    total = config.iterations
    batch = config.ppo.env_steps_per_iteration
    best_so_far = best_score(run_dir) if resume else None
    r_bar, judged = config.curriculum_r_bar(), config.judged_metric()
    values = curriculum_values(spec)
    t_start = t_limit = last_save = time.perf_counter()
    last_curve = -math.inf  # the first rolling checkpoint draws curriculum.png
    row: dict = {}
    try:
        with stop_on_signals() as flag, ThreadPoolExecutor(1) as worker:
            warming = worker.submit(run.evaluator_warmup(state))
            following = Run.build(then(config), devices, task_defaults=False) if then else None
            if following is not None and following.iteration is run.iteration:
                following = None  # the change is data the compiled iteration reads
            while it < total:
                t0 = time.perf_counter()
                state, metrics = run.iteration(state)
                # one transfer: the iteration's metrics and the curriculum it left
                metrics, curriculum = jax.device_get((metrics, state.curriculum))
                it += 1
                dt = time.perf_counter() - t0
                row = {
                    "iteration": it,
                    "env_steps": it * batch,
                    "wall_s": wall_offset + time.perf_counter() - t_start,
                    "steps_per_s": batch / dt,
                    **curriculum_row(spec, curriculum, judged, values),
                    **metrics_row(metrics),
                }
                if it == start + 1:
                    row["compile_s"] = dt
                    if time_after_compile:
                        t_limit = time.perf_counter()
                    if following is not None:  # after this call's own compile, not beside it
                        worker.submit(following.iteration_warmup(state))
                # read the flag once: a signal arriving later in this iteration is handled
                # at the next boundary, so "saved at N" is never said without the save
                stop = flag["stop"]
                out_of_time = config.max_minutes and (
                    time.perf_counter() - t_limit >= 60.0 * config.max_minutes
                )
                enough = stop_after and it - start >= stop_after
                reached = until_mu is not None and row["mu"] >= until_mu - threshold.ON_TOP
                last = it == total or stop or out_of_time or enough or reached
                score = None
                if (config.eval_every and it % config.eval_every == 0) or last:
                    warming.result()  # compiled (and any error it raised, raised here)
                    row |= run.eval_row(state)
                    score = target_score(row, r_bar, judged)
                learned = learned_enough(row, config.until_success)
                if learned:  # one batch passed the bar: judge the stop on more episodes
                    row |= run.confirmed_success(state, row["eval_mu1/success_rate"])
                    learned = row["eval_mu1/confirmed_success_rate"] >= config.until_success
                log.write(row)
                if score is not None and (best_so_far is None or score > best_so_far):
                    best = {"score": list(score), "mu": row["mu"]}
                    _save(run, run_dir, it, state, row["wall_s"], best)
                    best_so_far = score
                if reporter:
                    left = (
                        60.0 * config.max_minutes - (time.perf_counter() - t_limit)
                        if config.max_minutes
                        else None
                    )
                    reporter(row | {"total_iterations": total, "time_left_s": left})
                timed = config.checkpoint_minutes and (
                    time.perf_counter() - last_save >= 60.0 * config.checkpoint_minutes
                )
                if it % config.checkpoint_every == 0 or last or timed or learned:
                    curve = last or learned or time.perf_counter() - last_curve >= CURVE_EVERY_S
                    _save(run, run_dir, it, state, row["wall_s"], curve=curve)
                    last_save = time.perf_counter()
                    last_curve = last_save if curve else last_curve
                if stop:
                    say(f"{stop}: saved checkpoint at iteration {it} in {run_dir}")
                    break
                if out_of_time and it < total:
                    say(
                        f"time limit of {config.max_minutes:g} min: saved checkpoint at "
                        f"iteration {it} in {run_dir}"
                    )
                    break
                if learned:
                    rate = row["eval_mu1/confirmed_success_rate"]
                    n = row["eval_mu1/confirmed_episodes"]
                    until = config.until_success
                    say(
                        f"learned: {rate:.0%} success at mu = 1 over {n} episodes (until {until:g})"
                        f": saved checkpoint at iteration {it} in {run_dir}"
                    )
                    break
                if reached:  # only when no signal, time limit or success stopped it first
                    mu = row["mu"]
                    say(f"reached mu {mu:.4g}: saved checkpoint at iteration {it} in {run_dir}")
                    row["reached_until_mu"] = True  # after logging: for the caller alone
                    break
                if enough:
                    break
    finally:
        log.close()
    return row
