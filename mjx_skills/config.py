"""The run configuration: one frozen dataclass per concern, presets, and (de)serialisation.

A run is described by `TrainConfig` (what to train, for how long, how often to evaluate
and checkpoint) holding a `PPOConfig` and an `EnvConfig`. Presets are the defaults for a
device: `cpu` finishes in minutes on two cores, `gpu` is the full configuration. CLI
flags override single fields on top of a preset.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from mjx_skills.env import EnvConfig, default_impl
from mjx_skills.ppo import PPOConfig
from mjx_skills.task import Task, curriculum_metrics

# what a field absent from a saved run's config (or its checkpoint's) stood for when the
# run was saved, where the field's default now says something else: runs saved before
# they could name a curriculum metric judged the return
SAVED_BEFORE: dict[str, Any] = {"curriculum_metric": "return"}
MAX_CURRICULUM_WINDOW = 100.0  # episodes per env per decision
MAX_RETREAT_WINDOWS = 1000  # a patient retreat's patience and depth (windows, steps)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    task: str = "locomotion"
    # (name, value) pairs passed to the task's `make`, e.g. (("obstacle_height", 0.5),)
    task_options: tuple[tuple[str, float], ...] = ()
    total_steps: int = 200_000_000  # env (control) steps
    seed: int = 0
    eval_every: int = 25  # iterations between evaluations (0: only at the end)
    eval_envs: int = 256
    checkpoint_every: int = 50  # iterations between checkpoints (and at the end)
    checkpoint_minutes: float = 0.0  # also checkpoint when this much wall time passed (0: off)
    max_minutes: float = 0.0  # stop (with a checkpoint) after this long in one command (0: off)
    # stop (with a checkpoint) once an evaluation at mu = 1 (the policy's mode; confirmed on
    # train.CONFIRM_EPISODES) succeeds at least this often (0: off): a skill learned frees the GPU
    until_success: float = 0.0
    keep_checkpoints: int = 3
    mu_init: float = 0.0
    # the threshold rule's R_bar and step (None: the task's). The task's R_bar is chosen
    # for its reward; a study of the rule, or a batch size whose per-iteration mean return
    # is much less noisy than the one it was chosen with, may want another
    curriculum_threshold: float | None = None
    curriculum_step: float | None = None
    # how many finished episodes the rule pools before each decision, in units of num_envs
    # (1: about one per env; 0: each iteration's; None: the task's; see
    # curricula/threshold.py for why one iteration's episodes can mislead)
    curriculum_window: float | None = None
    # a window's mean return below this steps mu back down (None: mu never goes down; the
    # paper's rule); below R_bar, or mu would climb and fall on the same returns
    curriculum_retreat: float | None = None
    # a patient retreat (None, None: the plain one): mu steps down only after this many
    # windows below it in a row, and never more than `depth` steps under the highest mu
    # reached (None: down to 0), so a collapse meets lower obstacles without the whole
    # curriculum undone (curricula/threshold.py)
    curriculum_retreat_patience: int | None = None
    curriculum_retreat_depth: int | None = None
    # what the rule judges (None: the task's, `CurriculumSpec.judged`; the paper's is
    # "return", the episodic return): "success" or one of the task's episode stats (e.g.
    # the wall backflip's landed_flip) judges the window's mean of that instead, against a
    # threshold in its units (curriculum_threshold, then required unless the task has one
    # for it). A rule on the return advances past a skill whose failures got cheap: a
    # wall backflip's fall costing 4 let mu climb the wall while its landings fell from
    # ~30 % to 6-9 % (benchmarks/results/skills_cpu_probes.json)
    curriculum_metric: str | None = None
    # whether a move of mu restarts the episodes begun before it, at the new mu, so the
    # next window is played there from the next iteration on (ppo.restart_stale_episodes:
    # it halves the time between advances, and puts the envs back in phase)
    curriculum_restart: bool = False
    ppo: PPOConfig = PPOConfig()
    env: EnvConfig = EnvConfig()

    @property
    def iterations(self) -> int:
        return max(1, math.ceil(self.total_steps / self.ppo.env_steps_per_iteration))

    def get_task(self) -> Task:
        """The task this config trains, with its options (an unknown one: ValueError)."""
        from mjx_skills.tasks import get_task

        return get_task(self.task, dict(self.task_options))

    def judged_metric(self) -> str:
        """What the threshold rule judges: the config's metric, or the task's."""
        if self.curriculum_metric is not None:
            return self.curriculum_metric
        return self.get_task().curriculum.metric

    def curriculum_r_bar(self) -> float:
        """The threshold rule's R_bar, in the judged metric's units: the config's, or the
        task's for that metric (its R_bar for the return, as runs saved before a task
        judged another metric by default name it)."""
        if self.curriculum_threshold is not None:
            return self.curriculum_threshold
        spec = self.get_task().curriculum
        metric = self.judged_metric()
        r_bar = spec.threshold_for(metric)
        if r_bar is None:
            known = " and ".join(dict.fromkeys(("return", spec.metric)))  # each has one
            raise ValueError(
                f"curriculum metric {metric} needs a curriculum threshold in its units "
                f"(the task's are for the {known})"
            )
        return r_bar

    def curriculum_min_episodes(self) -> float:
        """Finished episodes (all devices) that each curriculum decision pools: the
        config's window, or the task's, times num_envs."""
        window = self.curriculum_window
        if window is None:
            window = self.get_task().curriculum.window
        return max(1.0, window * self.ppo.num_envs)

    def validate(self, num_devices: int = 1) -> None:
        if not 1 <= self.total_steps <= 10**15:
            raise ValueError(f"steps must be in 1..1e15, got {self.total_steps}")
        if self.eval_every < 0 or self.checkpoint_every < 1 or self.keep_checkpoints < 1:
            raise ValueError("eval_every must be >= 0, checkpoint_every and keep >= 1")
        if not self.checkpoint_minutes >= 0.0:
            raise ValueError(f"checkpoint_minutes must be >= 0, got {self.checkpoint_minutes}")
        if not 0.0 <= self.max_minutes <= 1e7:
            raise ValueError(f"max_minutes must be in [0, 1e7], got {self.max_minutes}")
        if not 0.0 <= self.until_success <= 1.0:
            raise ValueError(f"until_success must be in [0, 1], got {self.until_success}")
        if not 1 <= self.eval_envs <= 2**20:
            raise ValueError(f"eval_envs must be in 1..{2**20}, got {self.eval_envs}")
        if not 0.0 <= self.mu_init <= 1.0:
            raise ValueError(f"mu_init must be in [0, 1], got {self.mu_init}")
        r_bar = self.curriculum_threshold
        if r_bar is not None and not math.isfinite(r_bar):
            raise ValueError(f"curriculum threshold must be finite, got {r_bar}")
        if self.curriculum_step is not None and not 0.0 < self.curriculum_step <= 1.0:
            raise ValueError(f"curriculum step must be in (0, 1], got {self.curriculum_step}")
        window = self.curriculum_window
        if window is not None and not 0.0 <= window <= MAX_CURRICULUM_WINDOW:
            raise ValueError(
                f"curriculum window must be in [0, {MAX_CURRICULUM_WINDOW:g}], got {window}"
            )
        if not isinstance(self.curriculum_restart, bool):
            raise ValueError(
                f"curriculum_restart must be true or false, got {self.curriculum_restart!r}"
            )
        if not 0 <= self.seed < 2**31:
            raise ValueError(f"seed must be in [0, 2^31), got {self.seed}")
        task = self.get_task()  # unknown task or option, bad value
        self._validate_metric(curriculum_metrics(task))
        retreat = self.curriculum_retreat
        if retreat is not None:
            r_bar = self.curriculum_r_bar()
            if not (math.isfinite(retreat) and retreat < r_bar):
                judged = "" if self.judged_metric() == "return" else f" {self.judged_metric()}"
                raise ValueError(
                    f"curriculum retreat must be finite and below R_bar ({r_bar:g}{judged}), "
                    f"got {retreat}"
                )
        for name in ("patience", "depth"):
            value = getattr(self, f"curriculum_retreat_{name}")
            if value is None:
                continue
            if retreat is None:
                raise ValueError(f"curriculum retreat {name} needs a curriculum retreat (R)")
            if not 1 <= value <= MAX_RETREAT_WINDOWS:
                raise ValueError(
                    f"curriculum retreat {name} must be in 1..{MAX_RETREAT_WINDOWS}, got {value}"
                )
        self.ppo.validate(num_devices)
        self.env.validate()

    def _validate_metric(self, metrics: tuple[str, ...]) -> None:
        metric = self.judged_metric()
        if metric not in metrics:
            raise ValueError(
                f"curriculum metric must be one of {', '.join(metrics)} for {self.task}, "
                f"got {metric!r}"
            )
        r_bar = self.curriculum_r_bar()  # a metric the task has none for needs its own
        if metric == "success" and not 0.0 <= r_bar < 1.0:  # a rate passes it only above
            raise ValueError(f"a threshold on the success rate must be in [0, 1), got {r_bar:g}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """A saved run's config (config.json); fields it lacks read as `SAVED_BEFORE`
        says, then as their defaults."""
        d = SAVED_BEFORE | dict(d)
        ppo = PPOConfig(**d.pop("ppo", {}))
        env = EnvConfig(**d.pop("env", {}))
        options = tuple((str(k), float(v)) for k, v in d.pop("task_options", ()))
        return cls(**d, task_options=options, ppo=ppo, env=env)


PRESETS: dict[str, TrainConfig] = {
    # Two CPU cores: 64 envs, ~0.4 M env steps; compiles in about a minute, runs in minutes.
    "cpu": TrainConfig(
        total_steps=327_680,
        eval_every=10,
        eval_envs=16,
        checkpoint_every=10,
        ppo=PPOConfig(num_envs=64, unroll_length=32, num_minibatches=4, num_epochs=4),
    ),
    # One GPU: the full configuration, GAE laid out over the whole unroll (half the SGD
    # phase's time on an H200: sgd_gae_unroll_h200.json; 20-29 ms off each iteration on an
    # H100, the 0.5 training/raw target met under warp at 8192: throughput_gae20_h100.json).
    "gpu": TrainConfig(
        total_steps=200_000_000,
        eval_every=25,
        eval_envs=256,
        checkpoint_every=50,
        ppo=PPOConfig(
            num_envs=8192, unroll_length=20, num_minibatches=32, num_epochs=4, gae_unroll=20
        ),
    ),
    # A few seconds of training for smoke tests.
    "tiny": TrainConfig(
        total_steps=2_048,
        eval_every=2,
        eval_envs=4,
        checkpoint_every=2,
        ppo=PPOConfig(num_envs=16, unroll_length=16, num_minibatches=2, num_epochs=2),
    ),
}


# One GPU, flips: the CPU preset's PPO shape (unroll 32, 4 minibatches x 4 epochs) at 128
# envs, run on a GPU: many short iterations. The CPU runs (128 envs) found and landed the
# backflip in ~1100-1600 iterations, and at 128 envs an H100 runs ~9 iterations/s (at
# 8192, ~5): so the backflip met its target, mu = 1 at 3.0 min and 100 % of 1000 landed
# (benchmarks/results/skills.json). The step 0.3 takes the penalty ramp in four advances.
PRESETS["flip"] = dataclasses.replace(
    PRESETS["cpu"],
    total_steps=20_000_000,
    eval_every=50,
    eval_envs=128,
    checkpoint_every=50,
    curriculum_step=0.3,
    ppo=dataclasses.replace(PRESETS["cpu"].ppo, num_envs=128, learning_rate=1e-3),
)


def with_task_defaults(config: TrainConfig) -> TrainConfig:
    """The config with the task's own defaults written in (its reach, `EnvConfig.for_task`;
    its noise cap, `PPOConfig.for_task`), so a saved run keeps what it trained with after
    the task's defaults change."""
    task = config.get_task()
    return dataclasses.replace(
        _with_task_judging(config, task),
        env=config.env.for_task(task),
        ppo=config.ppo.for_task(task),
    )


def _with_task_judging(config: TrainConfig, task: Task) -> TrainConfig:
    """The task's curriculum metric written in where the run names none, with the task's
    threshold for it where the run gives none (a threshold given alone is in the task's
    metric's units). A run that names a metric keeps its threshold, or its lack of one: a
    run saved before its task judged another metric by default names the return and
    resumes on the task's R_bar, never on the new metric against that R_bar."""
    if config.curriculum_metric is not None:
        return config
    spec = task.curriculum
    threshold = config.curriculum_threshold
    if threshold is None:
        threshold = spec.threshold_for(spec.metric)
    return override(config, curriculum_metric=spec.metric, curriculum_threshold=threshold)


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """A nested config dict as {"ppo.num_envs": 8192, ...}."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        out |= flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v}
    return out


def override(config: TrainConfig, **fields: Any) -> TrainConfig:
    """Replace fields by name; `ppo.x` / `env.x` names reach the nested configs. None skips."""
    top, ppo, env = {}, {}, {}
    for name, value in fields.items():
        if value is None:
            continue
        group, _, field = name.rpartition(".")
        target = {"": top, "ppo": ppo, "env": env}.get(group)
        owner = {"": config, "ppo": config.ppo, "env": config.env}.get(group)
        if target is None or not hasattr(owner, field):
            raise ValueError(f"unknown config field {name!r}")
        target[field] = value
    return dataclasses.replace(
        config,
        **top,
        ppo=dataclasses.replace(config.ppo, **ppo),
        env=dataclasses.replace(config.env, **env),
    )


def with_default_impl(config: TrainConfig, num_devices: int = 1) -> TrainConfig:
    """`config` on the MJX implementation this machine trains it fastest with
    (`env.default_impl`): for a new run that names none."""
    return override(config, **{"env.impl": default_impl(config.ppo.num_envs, num_devices)})
