"""The PPO loss: brax's clipped surrogate, value and entropy terms, with its GAE's
backward recursion optionally unrolled.

This is `brax.training.agents.ppo.losses.compute_ppo_loss` at the settings we train
with (a scalar critic, no value clipping), same inputs, same metrics. Why our own: brax
runs GAE as a `lax.scan` over the unroll's T steps inside every minibatch's loss, so one
iteration's SGD walks num_epochs x num_minibatches T-step device loops (4 x 32 x 20 =
2560 loop steps at the GPU preset), each tiny. On a GPU each loop step costs at least a
kernel launch, so `unroll` = T, which lays the recursion out as straight-line code for
XLA to fuse, shortens the SGD phase: 62.4 -> 32.0 ms on an H200 at the GPU preset
(benchmarks/results/sgd_gae_unroll_h200.json; `breakdown.py --sgd-gae-unrolls 1,20`).
The maths does not change with it: tests/test_losses.py holds this loss equal to brax's
at both.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_skills.brax_parts import types as brax_types


def gae(
    truncation: jax.Array,
    termination: jax.Array,
    rewards: jax.Array,
    values: jax.Array,
    bootstrap_value: jax.Array,
    lambda_: float,
    discount: float,
    unroll: int = 1,
) -> tuple[jax.Array, jax.Array]:
    """Value targets vs and advantages, time-major [T, B] (brax's `compute_gae`): the
    recursion acc_t = delta_t + discount * lambda * acc_{t+1}, cut at terminations and
    truncations, run backwards over T with `unroll` steps per loop iteration."""
    live = 1.0 - truncation
    next_values = jnp.concatenate([values[1:], bootstrap_value[None]], axis=0)
    deltas = (rewards + discount * (1.0 - termination) * next_values - values) * live

    def back(acc, step):
        live_t, delta_t, termination_t = step
        acc = delta_t + discount * (1.0 - termination_t) * live_t * lambda_ * acc
        return acc, acc

    _, vs_minus_v = jax.lax.scan(
        back,
        jnp.zeros_like(bootstrap_value),
        (live, deltas, termination),
        reverse=True,
        unroll=unroll,
    )
    vs = vs_minus_v + values
    next_vs = jnp.concatenate([vs[1:], bootstrap_value[None]], axis=0)
    advantages = (rewards + discount * (1.0 - termination) * next_vs - values) * live
    return jax.lax.stop_gradient(vs), jax.lax.stop_gradient(advantages)


def ppo_loss(
    params,
    normalizer_params,
    data: brax_types.Transition,
    rng: jax.Array,
    ppo_network,
    entropy_cost: float | jax.Array,
    discounting: float,
    reward_scaling: float,
    gae_lambda: float,
    clipping_epsilon: float,
    normalize_advantage: bool = True,
    gae_unroll: int = 1,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """brax's PPO loss of `data` ([B, T] batch-major transitions) and its metrics."""
    dist = ppo_network.parametric_action_distribution
    data = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), data)  # time-major [T, B]
    logits = ppo_network.policy_network.apply(normalizer_params, params.policy, data.observation)

    def value(obs):
        return ppo_network.value_network.apply(normalizer_params, params.value, obs)

    baseline = value(data.observation)
    bootstrap_value = value(jax.tree.map(lambda x: x[-1], data.next_observation))

    truncation = data.extras["state_extras"]["truncation"]
    termination = (1.0 - data.discount) * (1.0 - truncation)
    vs, advantages = gae(
        truncation,
        termination,
        data.reward * reward_scaling,
        baseline,
        bootstrap_value,
        gae_lambda,
        discounting,
        gae_unroll,
    )
    if normalize_advantage:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    log_prob = dist.log_prob(logits, data.extras["policy_extras"]["raw_action"])
    ratio = jnp.exp(log_prob - data.extras["policy_extras"]["log_prob"])
    clipped = jnp.clip(ratio, 1.0 - clipping_epsilon, 1.0 + clipping_epsilon)
    policy_loss = -jnp.mean(jnp.minimum(ratio * advantages, clipped * advantages))
    v_loss = 0.5 * 0.5 * jnp.mean(jnp.square(vs - baseline))  # brax's 0.5 x vf_coefficient
    entropy_loss = -entropy_cost * jnp.mean(dist.entropy(logits, rng))
    total_loss = policy_loss + v_loss + entropy_loss

    new = dist.create_dist(logits)
    old = dist.create_dist(data.extras["policy_extras"]["distribution_params"])
    return total_loss, {
        "total_loss": total_loss,
        "policy_loss": policy_loss,
        "v_loss": v_loss,
        "entropy_loss": entropy_loss,
        "kl_mean": jnp.mean(new.kl_divergence(old)),
        "policy_dist_mean_std": jnp.mean(new.scale),
        "policy_dist_max_std": jnp.max(new.scale),
        "policy_dist_min_std": jnp.min(new.scale),
        "policy_dist_mean_loc": jnp.mean(new.loc),
        "policy_dist_max_loc": jnp.max(new.loc),
        "policy_dist_min_loc": jnp.min(new.loc),
    }
