"""What a task is: data plus pure functions, plugged into the env.

Each task module in `tasks/` builds one `Task`. The env calls its functions per env (vmap
adds the batch axis) with the `RobotState` of the step and the task's parameters for the
episode, which the task's curriculum derives from mu. Reward terms are sign-free and
named; their signed weights sit beside them in the task, and `weighted_reward` is the one
place where they are summed and scaled by the control period.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp

from mjx_skills.robot import GO1, RobotSpec, RobotState

CONTROL_DT = 0.01  # s: the policy runs at 100 Hz

Params = Any  # a flax struct of task parameters; must have a `termination_penalty` field
Memory = Any  # a pytree the task keeps per episode (e.g. accumulated pitch)


@dataclasses.dataclass(frozen=True)
class CurriculumSpec:
    """How the task's curriculum is driven and reported."""

    kind: str  # "task-driven" (mu changes the reward) or "environment-driven" (the world)
    quantity: str  # what mu sets, e.g. "target speed"
    unit: str  # unit of `value`, e.g. "m/s"
    threshold: float  # R_bar: the mean episodic return that earns an advance (the paper's)
    step: float  # how much mu grows per advance
    value: Callable[[jax.Array], jax.Array]  # mu -> the quantity, in `unit`
    # finished episodes the rule pools per decision, in units of num_envs (1: about one per
    # env; 0: each iteration's; see curricula/threshold.py)
    window: float = 1.0
    # what the rule judges by default, and against what, where not the return: e.g.
    # ("success", 0.85) for a task whose clean episodes earn less as mu grows, so that no
    # one return marks the same mastery at every height (tasks/running_jump.py). The return
    # keeps its R_bar (`threshold`) for a run that asks for the paper's rule
    judged: tuple[str, float] | None = None
    # other quantities mu sets, logged beside it: {"name_unit": mu -> value}
    also: Mapping[str, Callable[[jax.Array], jax.Array]] = dataclasses.field(default_factory=dict)

    @property
    def metric(self) -> str:
        """What the rule judges unless a run names another."""
        return self.judged[0] if self.judged else "return"

    def threshold_for(self, metric: str) -> float | None:
        """The task's threshold for judging `metric` (None: it has none)."""
        if metric == "return":
            return self.threshold
        return self.judged[1] if self.judged and metric == self.judged[0] else None


@dataclasses.dataclass(frozen=True)
class Task:
    name: str
    description: str
    scene: str  # MJCF file in mjx_skills/assets
    episode_length: int  # control steps (100 Hz)
    curriculum: CurriculumSpec
    params: Callable[[jax.Array], Params]  # mu -> parameters of an episode
    # (robot, action, last action, params, memory before this step) -> (total, terms)
    reward: Callable[[RobotState, jax.Array, jax.Array, Params, Memory], tuple[jax.Array, dict]]
    terminated: Callable[[RobotState, Params], jax.Array]
    init_memory: Callable[[], Memory]
    update_memory: Callable[[Memory, RobotState, Params], Memory]
    success: Callable[[Memory, RobotState, Params, jax.Array], jax.Array]
    command: Callable[[Params], jax.Array]  # task inputs appended to the observation
    # per-episode numbers to log (mean and max over finished episodes), e.g. max rotation
    episode_stats: Callable[[Memory], dict[str, jax.Array]] = lambda memory: {}
    # names of the scene's <pair>s the task reads: `RobotState.contacts[k]` is 1 when pair
    # k touched during the control step's substeps (e.g. a leg on an obstacle)
    contact_pairs: tuple[str, ...] = ()
    # params -> (mocap_pos [nmocap, 3], mocap_quat [nmocap, 4]): where the scene's mocap
    # bodies (obstacles, platforms, walls) stand in an episode; None keeps the MJCF poses
    place_mocap: Callable[[Params], tuple[jax.Array, jax.Array]] | None = None
    # (params, contacts of the last control step) -> world-frame wrench [6] (force, torque)
    # applied to the trunk during this control step (e.g. a wall's assistive push)
    assist: Callable[[Params, jax.Array], jax.Array] | None = None
    # rad of joint-target offset per unit of action (EnvConfig.action_scale overrides it):
    # how far from the home pose the policy can reach, which bounds how hard it can push
    action_scale: float = 0.5
    # (cap, from mu): the cap on the exploration noise's std that training uses for this
    # task where the run sets none (PPOConfig.max_action_std, max_action_std_from_mu);
    # None leaves it uncapped
    action_std_cap: tuple[float, float] | None = None
    robot: RobotSpec = GO1  # GO1_PLANAR for the 2-D tasks (its scene includes go1_planar.xml)
    # (robot, params) -> the cost of an episode that `terminated` ends at this step; a task
    # whose endings cost differently by cause (a running jump's touch against a fall) gives
    # its own; by default params' `termination_penalty` whatever the cause
    penalty: Callable[[RobotState, Params], jax.Array] = lambda robot, p: p.termination_penalty

    def summary(self) -> dict:
        c = self.curriculum
        return {
            "name": self.name,
            "description": self.description,
            "curriculum": f"{c.kind}: {c.quantity} {float(c.value(0.0)):g} -> "
            f"{float(c.value(1.0)):g} {c.unit}",
            "scene": self.scene,
            "episode_length": self.episode_length,
            "threshold": c.threshold,
            "curriculum_metric": c.metric,
            "curriculum_threshold": c.threshold_for(c.metric),
            "step": c.step,
            "curriculum_window": c.window,
            "curriculum_metrics": list(curriculum_metrics(self)),
            "action_scale": self.action_scale,
            "action_std_cap": list(self.action_std_cap) if self.action_std_cap else None,
        }


def curriculum_metrics(task: Task) -> tuple[str, ...]:
    """What the threshold rule can judge for `task` (`--curriculum-metric`): the return,
    the success, and the task's episode stats (their names, read off the shapes only)."""
    stats = jax.eval_shape(task.episode_stats, jax.eval_shape(task.init_memory))
    return ("return", "success", *sorted(stats))


def weighted_reward(
    terms: Mapping[str, jax.Array], weights: Mapping[str, float], dt: float
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Sum sign-free terms with signed weights, scaled by the control period.

    Returns the total and the weighted, dt-scaled contribution of each term (what is
    logged as `reward/<name>`), so a term's size in the logs is its share of the return.
    """
    if set(terms) != set(weights):
        raise ValueError(f"reward terms {sorted(terms)} and weights {sorted(weights)} differ")
    parts = {k: weights[k] * terms[k] * dt for k in terms if weights[k] != 0.0}
    total = sum(parts.values(), jnp.zeros(()))
    return total, parts
