"""PPO built from brax's parts, as one jitted training iteration.

`make_iteration` returns `iteration(train_state) -> (train_state, metrics)`, which does a
whole PPO iteration on the device: roll out every env for `unroll_length` control steps,
update the observation normaliser, let the curriculum decide on the episodes that
finished, then run the SGD epochs. It is data-parallel over the devices of a mesh: envs
are split along axis "d", gradients, normaliser statistics and curriculum statistics are
reduced across it, so every device holds the same parameters and the same mu.

From brax we take its PPO loss (GAE + clipped objective; `losses.ppo_loss` restates
`ppo.losses.compute_ppo_loss` so its GAE can run unrolled),
`ppo.networks` (policy/value MLPs and the inference fn) and `acme.running_statistics`
(observation normalisation); not `ppo.train` (DESIGN.md says why).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.sharding import Mesh
from jax.sharding import PartitionSpec as P

from mjx_skills import losses
from mjx_skills.brax_parts import distribution, running_statistics
from mjx_skills.brax_parts import losses as ppo_losses
from mjx_skills.brax_parts import networks as ppo_networks
from mjx_skills.brax_parts import types as brax_types
from mjx_skills.curricula import threshold
from mjx_skills.env import Env, EnvState, StepOutput
from mjx_skills.task import Task

AXIS = "d"  # the mesh axis envs are split along
NETWORKS = {"small": (128, 128), "large": (256, 256)}
# Upper bounds that catch typos (10**30 envs) before they fail deep inside XLA.
LIMITS = {
    "num_envs": 2**22,
    "unroll_length": 10_000,
    "num_minibatches": 2**22,
    "num_epochs": 1000,
    "gae_unroll": 10_000,
}
MAX_LAYER = 65_536
# The observation normaliser's floor on a feature's std (brax's default is 1e-6; rsl_rl
# adds 1e-2). A feature held constant for a while (the curriculum value an env-driven task
# observes, while mu stays 0) gets a std near zero (~6e-6, float32 noise), and its first
# change of 4 mm then reached the policy as ~650: a CPU-trained double jump's KL jumped to 10^11
# in the update after mu first moved, and the policy collapsed to standing still.
OBS_STD_MIN = 1e-2
# The KL-adaptive learning rate (`desired_kl` > 0), rsl_rl's schedule: after each
# minibatch, divide the rate by LR_FACTOR when the minibatch's KL exceeds twice the
# target, multiply by it below half the target, and keep it within LR_RANGE.
LR_FACTOR = 1.5
LR_RANGE = (1e-5, 1e-2)
# A typo guard for max_action_std: past a std of ~3 a tanh-squashed action mostly sits at a
# bound already, so no useful cap is near it.
MAX_ACTION_STD = 100.0
# mu is a float32 sum of curriculum steps, which falls short of the decimal it stands for
# (11 steps of 0.02 make 0.21999997): a value "from mu M" holds within this of M.
MU_TOLERANCE = 1e-5
COMMAND_NORMALIZATIONS = ("running", "curriculum")


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    num_envs: int = 8192
    unroll_length: int = 20
    num_minibatches: int = 32
    num_epochs: int = 4
    learning_rate: float = 3e-4  # the fixed rate, or the adaptive rate's start
    # > 0: adapt the learning rate to this KL per minibatch (see LR_FACTOR); 0: fixed.
    # On the CPU (seed 0) the backflip found its turn at iteration 154 at lr 1e-3, 535 at
    # 3e-4, but did not hold the landing; seeds 1 and 2 at 1e-3 found none in ~700, so the
    # first turn is a rare event and one seed cannot rank rates
    # (benchmarks/results/learning_rate_cpu.json). A rate that can rise early and fall late
    # is what rsl_rl's legged robots use. At 0.01 it settled near 4e-4 there and found no
    # turn in 585 iterations; ~0.02 is the next to try (unmeasured).
    desired_kl: float = 0.0
    entropy_cost: float = 1e-2
    # The entropy cost at mu = 1, linear in mu from `entropy_cost` at mu = 0 (None: fixed).
    # The bonus keeps the exploration noise wide (std ~0.65), which finds the flip; at the
    # full landing penalty the same noise makes sampled flips fall: a backflip's best
    # checkpoint landed 99.6 % on its mode, 48.4 % sampled, and training, which optimises
    # the sampled return, moved the turn onto the ground until the mode landed 7.8 %
    # (benchmarks/results/skills.json, backflip seeds). Less bonus late lets the noise narrow.
    entropy_cost_final: float | None = None
    # The exploration noise's ceiling: each action's std (before the tanh) is capped here in
    # the rollouts, the log-probabilities and the entropy bonus alike (None: brax's
    # uncapped, state-dependent std). A CPU-trained wall backflip's mode landed 33.6 % of
    # 256 flips at mu 0 but its sampled policy (mean std 0.73) 4.3 %, and the curriculum
    # judges the sampled ones; capped at 0.2 / 0.4 the same checkpoint landed 25.8 / 19.9 %
    # (benchmarks/results/noise_curve_wall_backflip.json); that run forked at 0.3 took mu
    # from 0.04 (stalled there for 850 iterations) to 0.22 in 80 min, its sampled flips
    # landing 26-39 % against 5 % (skills_cpu_probes.json, wall_backflip_rbar_5_cap_0.3).
    max_action_std: float | None = None
    # The curriculum value from which the cap holds in training (0: from the first
    # iteration); below it the noise is brax's own. From scratch the capped wall backflip
    # reached mu 0.04 sooner (iteration 1008 against 1559) but its mode learned no landing
    # (2 % of 256 at iteration 1790 against 33.6 % uncapped at 2411), and the curriculum
    # stalled there as the uncapped one did: the wide noise finds the landing, the cap then
    # keeps it (skills_cpu_probes.json, wall_backflip_rbar_5_cap_0.3_from_scratch). Sampled
    # evaluations always use the cap: the target mu is past it.
    max_action_std_from_mu: float = 0.0
    discount: float = 0.99  # 1 s horizon at 100 Hz
    gae_lambda: float = 0.95
    # control steps of GAE's backward recursion per device loop step (losses.gae): 1 is
    # brax's scan, a loop step per control step; unroll_length lays it out whole, no loop
    # in any of the num_epochs x num_minibatches SGD steps. The same maths either way. On
    # an H200 at the GPU preset, 20 (or 5) halves the SGD phase (62 -> 32 ms,
    # sgd_gae_unroll_h200.json), so that preset sets 20; on 2 CPU cores it was slower.
    gae_unroll: int = 1
    clipping_epsilon: float = 0.2
    max_grad_norm: float = 1.0
    reward_scaling: float = 1.0
    network: str = "small"  # "small" (128x128), "large" (256x256) or sizes like "512,256"
    normalize_observations: bool = True
    # How the observed curriculum command (an env-driven task's obstacle, platform or wall)
    # is scaled: "running", with the other features (its std then sits at the floor while mu
    # holds, and the first step of mu arrives as several std: the wall's first 2.25 deg
    # after 2650 iterations at 45 came as 3.9 and moved the wall backflip's mean action by
    # as much as the action itself, 0.28 against 0.30; it stopped running at the wall
    # within 10 iterations); "curriculum", by its range over mu (the mid-point and
    # half-range between mu = 0 and 1), so a step of mu moves it by a small share of that
    # range (the wall's 2.25 deg: 0.1).
    command_normalization: str = "running"

    @property
    def hidden_layers(self) -> tuple[int, ...]:
        if self.network in NETWORKS:
            return NETWORKS[self.network]
        try:
            sizes = tuple(int(s) for s in self.network.split(","))
        except ValueError:
            sizes = ()
        if not sizes or min(sizes) < 1 or max(sizes) > MAX_LAYER:
            raise ValueError(
                f"network must be 'small', 'large' or layer sizes (1..{MAX_LAYER}) like "
                f"'256,128', "
                f"got {self.network!r}"
            )
        return sizes

    @property
    def env_steps_per_iteration(self) -> int:
        return self.num_envs * self.unroll_length

    def for_task(self, task: Task) -> PPOConfig:
        """This config with the task's noise cap (`Task.action_std_cap`) written in where
        it sets neither the cap nor where it starts: the one place that rule lives."""
        chosen = self.max_action_std is not None or self.max_action_std_from_mu != 0.0
        if task.action_std_cap is None or chosen:  # a start given alone: validate refuses it
            return self
        cap, from_mu = task.action_std_cap
        return dataclasses.replace(self, max_action_std=cap, max_action_std_from_mu=from_mu)

    def validate(self, num_devices: int = 1) -> None:
        for name, most in LIMITS.items():
            v = getattr(self, name)
            if not 1 <= v <= most:
                raise ValueError(f"{name} must be in 1..{most}, got {v}")
        if self.num_envs % num_devices:
            raise ValueError(
                f"num_envs {self.num_envs} must divide evenly over {num_devices} devices"
            )
        if (self.num_envs // num_devices) % self.num_minibatches:
            raise ValueError(
                f"num_envs per device ({self.num_envs // num_devices}) must be divisible "
                f"by num_minibatches ({self.num_minibatches})"
            )
        for name in ("learning_rate", "discount", "gae_lambda", "clipping_epsilon"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise ValueError(f"{name} must be in (0, 1], got {v}")
        if not 0.0 <= self.desired_kl <= 1.0:
            raise ValueError(
                f"desired_kl must be in [0, 1] (0: a fixed rate), got {self.desired_kl}"
            )
        if not (self.entropy_cost >= 0.0 and self.max_grad_norm > 0.0 and self.reward_scaling > 0):
            raise ValueError("entropy_cost must be >= 0, max_grad_norm and reward_scaling > 0")
        final = self.entropy_cost_final
        if final is not None and not 0.0 <= final <= 1.0:
            raise ValueError(f"entropy_cost_final must be in [0, 1], got {final}")
        cap = self.max_action_std
        if cap is not None and not 0.0 < cap <= MAX_ACTION_STD:
            raise ValueError(f"max_action_std must be in (0, {MAX_ACTION_STD:g}], got {cap}")
        if not 0.0 <= self.max_action_std_from_mu <= 1.0:
            raise ValueError(
                f"max_action_std_from_mu must be in [0, 1], got {self.max_action_std_from_mu}"
            )
        if self.max_action_std_from_mu > 0.0 and cap is None:
            raise ValueError("max_action_std_from_mu needs a cap (max_action_std)")
        if self.command_normalization not in COMMAND_NORMALIZATIONS:
            raise ValueError(
                f"command_normalization must be one of {', '.join(COMMAND_NORMALIZATIONS)}, "
                f"got {self.command_normalization!r}"
            )
        self.hidden_layers  # noqa: B018  (raises on a bad network spec)


@struct.dataclass
class TrainState:
    params: ppo_losses.PPONetworkParams
    opt_state: optax.OptState
    normalizer: running_statistics.RunningStatisticsState
    env_state: EnvState  # [num_envs, ...], split over the devices
    curriculum: threshold.CurriculumState
    key: jax.Array
    iteration: jax.Array  # int32: finished iterations


class CappedTanhNormal(distribution.NormalTanhDistribution):
    """brax's tanh-squashed normal with its std held at or under `max_std`. Sampling,
    log-probabilities, entropy and KL all read `create_dist`, so PPO stays on-policy; the
    mode (tanh of the mean) is the uncapped policy's."""

    def __init__(self, event_size: int, max_std: float):
        super().__init__(event_size)
        self.event_size, self.max_std = event_size, max_std

    def create_dist(self, parameters):
        dist = super().create_dist(parameters)
        return type(dist)(loc=dist.loc, scale=jnp.minimum(dist.scale, self.max_std))


def make_networks(env: Env, cfg: PPOConfig) -> ppo_networks.PPONetworks:
    normalize = (
        running_statistics.normalize
        if cfg.normalize_observations
        else brax_types.identity_observation_preprocessor
    )
    networks = ppo_networks.make_ppo_networks(
        env.observation_size,
        env.action_size,
        preprocess_observations_fn=normalize,
        policy_hidden_layer_sizes=cfg.hidden_layers,
        value_hidden_layer_sizes=cfg.hidden_layers,
    )
    if cfg.max_action_std is None:
        return networks
    capped = CappedTanhNormal(env.action_size, cfg.max_action_std)
    return networks.replace(parametric_action_distribution=capped)


def networks_at(networks: ppo_networks.PPONetworks, cfg: PPOConfig, mu: jax.Array):
    """The networks training samples and updates at curriculum value mu (its mean over
    envs, if per env): capped as `make_networks` made them once mu reaches
    `max_action_std_from_mu`, uncapped below it."""
    if cfg.max_action_std is None or cfg.max_action_std_from_mu == 0.0:
        return networks
    on = jnp.mean(mu) >= cfg.max_action_std_from_mu - MU_TOLERANCE
    cap = jnp.where(on, jnp.float32(cfg.max_action_std), jnp.float32(jnp.inf))
    dist = CappedTanhNormal(networks.parametric_action_distribution.event_size, cap)
    return networks.replace(parametric_action_distribution=dist)


def make_optimizer(cfg: PPOConfig) -> optax.GradientTransformation:
    """Clipped Adam. With `desired_kl` the rate lives in the optimizer state
    (`opt_state.hyperparams["learning_rate"]`), where `sgd` adapts it."""

    def clipped_adam(learning_rate):
        return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(learning_rate))

    if cfg.desired_kl > 0.0:
        return optax.inject_hyperparams(clipped_adam)(learning_rate=cfg.learning_rate)
    return clipped_adam(cfg.learning_rate)


def adapt_learning_rate(rate: jax.Array, kl: jax.Array, desired_kl: float) -> jax.Array:
    """The next minibatch's rate: lower after a step that moved the policy too far (KL
    over twice the target), higher after one that barely moved it (under half)."""
    rate = jnp.where(kl > 2.0 * desired_kl, rate / LR_FACTOR, rate)
    rate = jnp.where(kl < 0.5 * desired_kl, rate * LR_FACTOR, rate)
    return jnp.clip(rate, *LR_RANGE).astype(jnp.float32)


def make_mesh(devices=None) -> Mesh:
    import numpy as np

    return Mesh(np.array(devices if devices is not None else jax.local_devices()), (AXIS,))


def state_specs(state: TrainState) -> TrainState:
    """Partition specs: env state split along the envs, everything else replicated."""
    return TrainState(
        params=P(),
        opt_state=P(),
        normalizer=P(),
        env_state=P(AXIS),
        curriculum=P(),
        key=P(),
        iteration=P(),
    )


def per_env(mu: jax.Array, n: int) -> jax.Array:
    """A scalar or per-env mu as one value per env."""
    return jnp.broadcast_to(jnp.asarray(mu, jnp.float32), (n,))


def init_train_state(
    env: Env, networks, optimizer, cfg: PPOConfig, curriculum, key: jax.Array
) -> TrainState:
    """A fresh training state (unsharded; see `shard_state`)."""
    key, k_policy, k_value, k_env = jax.random.split(key, 4)
    params = ppo_losses.PPONetworkParams(
        policy=networks.policy_network.init(k_policy),
        value=networks.value_network.init(k_value),
    )
    mu = per_env(curriculum.mu, cfg.num_envs)
    env_state = env.reset_batch(jax.random.split(k_env, cfg.num_envs), mu)
    return TrainState(
        params=params,
        opt_state=optimizer.init(params),
        normalizer=with_command_scale(
            running_statistics.init_state(
                jax.ShapeDtypeStruct((env.observation_size,), jnp.float32)
            ),
            env,
            cfg,
        ),
        env_state=env_state,
        curriculum=curriculum,
        key=key,
        iteration=jnp.zeros((), jnp.int32),
    )


def shard_state(state: TrainState, mesh: Mesh) -> TrainState:
    """Place a host or device state on the mesh: envs split, the rest replicated."""
    shardings = jax.tree.map(
        lambda spec: jax.sharding.NamedSharding(mesh, spec),
        state_specs(state),
        is_leaf=lambda x: isinstance(x, P),
    )
    # jnp.asarray(x, dtype) drops weak types, so a fresh and a restored state (numpy has
    # none) give the jitted iteration the same signature: no recompile on resume.
    return jax.tree.map(
        lambda sharding, sub: jax.tree.map(
            lambda x: jax.device_put(jnp.asarray(x, jnp.asarray(x).dtype), sharding), sub
        ),
        shardings,
        state,
        is_leaf=lambda x: isinstance(x, jax.sharding.NamedSharding),
    )


def rollout(
    env: Env, policy, env_state: EnvState, mu: jax.Array, key: jax.Array, length: int
) -> tuple[EnvState, brax_types.Transition, StepOutput]:
    """Scan `length` control steps over the batched env (batch axis inside the scan).

    Returns the final state, the transitions and the step outputs, both time-major [T, B].
    """

    def one_step(state: EnvState, key: jax.Array):
        action, policy_extras = policy(state.obs, key)
        next_state, out = env.step_batch(state, action, mu)
        transition = brax_types.Transition(
            observation=state.obs,
            action=action,
            reward=out.reward,
            discount=1.0 - out.terminated.astype(jnp.float32),
            next_observation=next_state.obs,
            extras={
                "policy_extras": policy_extras,
                "state_extras": {"truncation": out.truncated.astype(jnp.float32)},
            },
        )
        return next_state, (transition, out)

    env_state, (transitions, outs) = jax.lax.scan(
        one_step, env_state, jax.random.split(key, length)
    )
    return env_state, transitions, outs


def restart_stale_episodes(env: Env, env_state: EnvState, mu: jax.Array, key: jax.Array):
    """The batch with every episode begun at another mu than `mu` [B] (the curriculum just
    moved) restarted at it; the others go on. Such an episode's finish would not count
    (`counted_episodes`), and where the envs run in phase the episodes that end at the
    decision have restarted at the old mu before it is taken, so without this each advance
    waits a whole uncounted episode (on the CPU: an advance every 19 iterations against 10,
    benchmarks/results/curriculum_restart_cpu.json). The price: every env starts together
    again, so for a while each update sees one phase of the episode. The rollout just
    collected bootstraps from the states cut here, as at any rollout's end. Resets only
    where some episode is stale, so an iteration that moved no mu costs one comparison."""
    stale = env_state.mu != mu

    def pick(fresh: jax.Array, old: jax.Array) -> jax.Array:  # per env, over any trailing axes
        return jnp.where(stale.reshape(stale.shape + (1,) * (old.ndim - 1)), fresh, old)

    def restart(state: EnvState) -> EnvState:
        return jax.tree.map(pick, env.reset_batch(jax.random.split(key, mu.shape[0]), mu), state)

    return jax.lax.cond(jnp.any(stale), restart, lambda state: state, env_state)


def counted_episodes(outs: StepOutput, mu: jax.Array) -> jax.Array:
    """Episodes that finished in a rollout at curriculum value `mu` [T, B].

    Episodes that started before the last advance were played at an easier mu: counting
    them would let mu run ahead of the policy (an episode spans many iterations).
    """
    return outs.done & (outs.episode_mu == mu)


def episode_totals(outs: StepOutput, counted: jax.Array) -> dict[str, jax.Array]:
    """Sums over the `counted` episodes (to be psum'd across devices)."""
    done = counted.astype(jnp.float32)
    return {
        "episodes": done.sum(),
        "return_sum": (done * outs.episode_return).sum(),
        "success_sum": (done * outs.success).sum(),
        "length_sum": (done * outs.episode_length).sum(),
        "terminated": outs.terminated.astype(jnp.float32).sum(),
        "diverged": outs.diverged.astype(jnp.float32).sum(),
        **{f"stat_sum/{k}": (done * v).sum() for k, v in outs.episode_stats.items()},
    }


def episode_maxima(outs: StepOutput, counted: jax.Array) -> dict[str, jax.Array]:
    """Largest per-episode task stat over the `counted` episodes."""
    return {
        f"episode/{k}_max": jnp.max(jnp.where(counted, v, -jnp.inf))
        for k, v in outs.episode_stats.items()
    }


def update_normalizer(
    normalizer: running_statistics.RunningStatisticsState, observations: jax.Array
) -> running_statistics.RunningStatisticsState:
    """Add a rollout's observations to the running statistics, reduced across devices."""
    return running_statistics.update(
        normalizer, observations, std_min_value=OBS_STD_MIN, pmap_axis_name=AXIS
    )


def command_scale(env: Env) -> tuple[np.ndarray, np.ndarray]:
    """The observed command's mid-point and half-range between mu = 0 and mu = 1 (a
    feature the curriculum does not move keeps a scale of 1). Constants, also in a trace."""

    def command_at(mu: float) -> np.ndarray:
        with jax.ensure_compile_time_eval():
            command = env.task.command(env.task.params(jnp.float32(mu)))
            return np.asarray(command, np.float32).reshape(-1)

    low, high = command_at(0.0), command_at(1.0)
    half = np.abs(high - low) / 2.0
    return (low + high) / 2.0, np.where(half > 1e-6, half, 1.0).astype(np.float32)


def with_command_scale(
    normalizer: running_statistics.RunningStatisticsState, env: Env, cfg: PPOConfig
) -> running_statistics.RunningStatisticsState:
    """The statistics with the command's features (the observation's last) scaled by
    the curriculum's range, under command_normalization "curriculum"; else as they are."""
    if cfg.command_normalization != "curriculum" or not env.command_size:
        return normalizer
    center, scale = command_scale(env)
    k = env.command_size
    return normalizer.replace(
        mean=normalizer.mean.at[-k:].set(center), std=normalizer.std.at[-k:].set(scale)
    )


def sgd(loss_fn, optimizer, params, opt_state, normalizer, data, key, cfg: PPOConfig):
    """`num_epochs` passes over `data` ([B, T] batch-major), in `num_minibatches` of envs."""

    def minibatch_step(carry, minibatch):
        params, opt_state, key = carry
        key, k_loss = jax.random.split(key)
        (_, metrics), grads = jax.value_and_grad(loss_fn, has_aux=True)(
            params, normalizer, minibatch, k_loss
        )
        grads = jax.lax.pmean(grads, AXIS)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        if cfg.desired_kl > 0.0:  # the same KL, so the same rate, on every device
            rate = opt_state.hyperparams["learning_rate"]
            metrics = metrics | {"learning_rate": rate}
            kl = jax.lax.pmean(metrics["kl_mean"], AXIS)
            hyperparams = {"learning_rate": adapt_learning_rate(rate, kl, cfg.desired_kl)}
            opt_state = opt_state._replace(hyperparams=hyperparams)
        return (optax.apply_updates(params, updates), opt_state, key), metrics

    def epoch(carry, _):
        params, opt_state, key = carry
        key, k_perm = jax.random.split(key)
        perm = jax.random.permutation(k_perm, jax.tree.leaves(data)[0].shape[0])
        shuffled = jax.tree.map(
            lambda x: x[perm].reshape((cfg.num_minibatches, -1) + x.shape[1:]), data
        )
        return jax.lax.scan(minibatch_step, (params, opt_state, key), shuffled)

    (params, opt_state, _), metrics = jax.lax.scan(
        epoch, (params, opt_state, key), None, length=cfg.num_epochs
    )
    return params, opt_state, jax.tree.map(jnp.mean, metrics)


def make_loss_fn(networks, cfg: PPOConfig):
    """brax's clipped PPO loss (`losses.ppo_loss`) with this config's discount, GAE and
    clipping; the entropy cost is left as a keyword (it may follow mu, `entropy_cost_at`)."""
    return functools.partial(
        losses.ppo_loss,
        ppo_network=networks,
        discounting=cfg.discount,
        reward_scaling=cfg.reward_scaling,
        gae_lambda=cfg.gae_lambda,
        clipping_epsilon=cfg.clipping_epsilon,
        normalize_advantage=True,
        gae_unroll=cfg.gae_unroll,
    )


def entropy_cost_at(cfg: PPOConfig, mu: jax.Array) -> float | jax.Array:
    """The entropy cost at curriculum value mu (its mean over envs, if per env)."""
    if cfg.entropy_cost_final is None:
        return cfg.entropy_cost
    return cfg.entropy_cost + (cfg.entropy_cost_final - cfg.entropy_cost) * jnp.mean(mu)


def update(loss_fn, optimizer, cfg: PPOConfig, ts: TrainState, normalizer, data, key):
    """An iteration's SGD step: `sgd` on the rollout's time-major `data`, made batch-major,
    with the entropy cost at ts's mu (reported among the losses as `entropy_cost`).
    `normalizer` is passed apart from ts: the iteration has just added this rollout to it."""
    data = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), data)
    entropy_cost = entropy_cost_at(cfg, ts.curriculum.mu)
    loss = functools.partial(loss_fn, entropy_cost=entropy_cost)
    params, opt_state, losses = sgd(
        loss, optimizer, ts.params, ts.opt_state, normalizer, data, key, cfg
    )
    return params, opt_state, losses | {"entropy_cost": jnp.asarray(entropy_cost, jnp.float32)}


def judged_sum(totals: dict[str, jax.Array], metric: str) -> jax.Array:
    """The sum over the counted episodes of what the curriculum judges (`episode_totals`):
    the return (the paper's rule), the success, or a task's episode stat by its name."""
    if metric in ("return", "success"):
        return totals[f"{metric}_sum"]
    return totals[f"stat_sum/{metric}"]


def make_iteration(
    env: Env,
    networks,
    optimizer,
    cfg: PPOConfig,
    mesh: Mesh,
    curriculum_min_episodes: float = 1.0,
    curriculum_retreat: float | None = None,
    curriculum_metric: str = "return",
    curriculum_restart: bool = False,
):
    """Build the jitted, data-parallel PPO iteration: `TrainState -> (TrainState, metrics)`.
    Each curriculum decision pools `curriculum_min_episodes` finished episodes (all devices),
    judges their mean `curriculum_metric` (`judged_sum`) and, below `curriculum_retreat`
    (None: never), steps mu down. With `curriculum_restart`, a move of mu restarts the
    episodes begun before it (`restart_stale_episodes`)."""
    local_envs = cfg.num_envs // mesh.size

    def iteration(ts: TrainState) -> tuple[TrainState, dict]:
        key, next_key = jax.random.split(ts.key)
        key = jax.random.fold_in(key, jax.lax.axis_index(AXIS))  # per-device randomness
        k_rollout, k_sgd = jax.random.split(key)
        # the rollout and the update sample from one distribution: on-policy at any mu
        nets = networks_at(networks, cfg, ts.curriculum.mu)
        make_policy = ppo_networks.make_inference_fn(nets)
        loss_fn = make_loss_fn(nets, cfg)

        # 1. Roll out at the current mu.
        mu = per_env(ts.curriculum.mu, local_envs)
        policy = make_policy((ts.normalizer, ts.params.policy))
        env_state, data, outs = rollout(env, policy, ts.env_state, mu, k_rollout, cfg.unroll_length)

        # 2. Observation statistics, reduced across devices.
        normalizer = ts.normalizer
        if cfg.normalize_observations:
            normalizer = with_command_scale(
                update_normalizer(normalizer, data.observation), env, cfg
            )

        # 3. Curriculum: the threshold rule on a window of finished episodes, all devices.
        counted = counted_episodes(outs, mu)
        totals = jax.lax.psum(episode_totals(outs, counted), AXIS)
        curriculum = threshold.advance(
            ts.curriculum,
            judged_sum(totals, curriculum_metric),
            totals["episodes"],
            curriculum_min_episodes,
            curriculum_retreat,
        )
        if curriculum_restart:  # static: without it the iteration compiles as before
            k_restart = jax.random.fold_in(k_rollout, 1)  # leaves the other keys as they were
            env_state = restart_stale_episodes(
                env, env_state, per_env(curriculum.mu, local_envs), k_restart
            )

        # 4. SGD epochs on the rollout.
        params, opt_state, losses = update(loss_fn, optimizer, cfg, ts, normalizer, data, k_sgd)

        means = {
            **{f"loss/{k}": v for k, v in losses.items()},
            **{f"reward/{k}": v.mean() for k, v in outs.terms.items()},
            "step_reward": outs.reward.mean(),
        }
        maxima = jax.lax.pmax(episode_maxima(outs, counted), AXIS)
        # the batch's worst step: an outlier (jittering physics) shows here, not in means
        worst = {"step_reward_min": jax.lax.pmin(outs.reward.min(), AXIS)}
        metrics = totals | maxima | worst | jax.lax.pmean(means, AXIS)  # totals: summed
        new_state = TrainState(
            params=params,
            opt_state=opt_state,
            normalizer=normalizer,
            env_state=env_state,
            curriculum=curriculum,
            key=next_key,
            iteration=ts.iteration + 1,
        )
        return new_state, metrics

    @functools.partial(jax.jit, donate_argnums=0)
    def run(ts: TrainState):
        specs = state_specs(ts)
        # MJX's solver mixes device-varying and invariant values in its conds, which the
        # varying-manual-axes check rejects; replication of the P() outputs is guaranteed
        # by the psum/pmean reductions above instead.
        sharded = jax.shard_map(
            iteration, mesh=mesh, in_specs=(specs,), out_specs=(specs, P()), check_vma=False
        )
        return sharded(ts)

    return run


def make_evaluator(env: Env, networks, num_envs: int, deterministic: bool = True):
    """Build a jitted evaluation: one episode per env at a given mu, of the policy's mode
    (`deterministic`, what skills are judged by) or of sampled actions (what training
    rolls out: a fragile skill can succeed far more often one way than the other).

    `evaluate(params, normalizer, mu, key) -> {return, success_rate, episode_length,
    <the task's episode stats>}` (means over the episodes; e.g. `max_rotation`). `mu` is a
    scalar, or a vector of M values: then `num_envs` envs per value step in one batch (the
    same start states for each) and every mean is an [M] vector. One scan of M x num_envs
    envs costs about what one of num_envs does on a GPU (a few hundred envs leave it
    latency-bound), so training evaluates at the current mu and at mu = 1 in one call.
    Every episode ends within `episode_length` steps, so one scan of that length sees all.
    """
    make_policy = ppo_networks.make_inference_fn(networks)
    length = env.task.episode_length

    @jax.jit
    def evaluate(params, normalizer, mu, key):
        policy = make_policy((normalizer, params.policy), deterministic=deterministic)
        mus = jnp.atleast_1d(jnp.asarray(mu, jnp.float32))
        groups, n = mus.shape[0], mus.shape[0] * num_envs
        env_mu = jnp.repeat(mus, num_envs)
        state = env.reset_batch(jnp.concatenate([jax.random.split(key, num_envs)] * groups), env_mu)
        zeros = jnp.zeros(n)
        stats = {k: zeros for k in env.task.episode_stats(env.task.init_memory())}
        # per env: its first episode's return, length, success and stats
        first_episode = {"return": zeros, "episode_length": zeros, "success": zeros, **stats}

        def one_step(carry, step_key):
            state, finished, ep = carry
            action, _ = policy(state.obs, step_key)
            state, out = env.step_batch(state, action, env_mu)
            first = out.done & ~finished
            now = {
                "return": out.episode_return,
                "episode_length": out.episode_length,
                "success": out.success,
                **out.episode_stats,
            }
            ep = {k: jnp.where(first, now[k].astype(jnp.float32), v) for k, v in ep.items()}
            return (state, finished | out.done, ep), None

        init = (state, zeros.astype(bool), first_episode)
        # the resets keep `key` itself, so a deterministic evaluation's starts do not
        # depend on `deterministic`
        step_keys = jax.random.split(jax.random.fold_in(key, 1), length)
        (_, _, ep), _ = jax.lax.scan(one_step, init, step_keys)
        means = {k: v.reshape(groups, num_envs).mean(axis=1) for k, v in ep.items()}
        if jnp.ndim(mu) == 0:
            means = {k: v[0] for k, v in means.items()}
        means["success_rate"] = means.pop("success")
        return means

    return evaluate
