"""mjx_skills.losses restates brax's PPO loss so its GAE can run unrolled: it must equal
brax's `compute_ppo_loss` (value, metrics and gradients), unrolled or not."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_skills import losses
from mjx_skills.brax_parts import losses as brax_losses
from mjx_skills.brax_parts import networks as ppo_networks
from mjx_skills.brax_parts import running_statistics
from mjx_skills.brax_parts import types as brax_types

OBS, ACT, B, T = 7, 3, 4, 6
SETTINGS = dict(discounting=0.97, reward_scaling=2.0, gae_lambda=0.9, clipping_epsilon=0.2)


@pytest.fixture(scope="module")
def case():
    """Small networks, their parameters, and a [B, T] batch with terminations and
    truncations in it, as a rollout leaves them."""
    networks = ppo_networks.make_ppo_networks(
        OBS,
        ACT,
        preprocess_observations_fn=running_statistics.normalize,
        policy_hidden_layer_sizes=(16, 16),
        value_hidden_layer_sizes=(16, 16),
    )
    k = jax.random.split(jax.random.PRNGKey(3), 8)
    params = brax_losses.PPONetworkParams(
        policy=networks.policy_network.init(k[0]), value=networks.value_network.init(k[1])
    )
    normalizer = running_statistics.init_state(jax.ShapeDtypeStruct((OBS,), jnp.float32))
    obs = jax.random.normal(k[2], (B, T, OBS))
    # the behaviour policy: these parameters' own, its log-probabilities nudged, so the
    # ratio moves off 1 without overflowing
    logits = networks.policy_network.apply(normalizer, params.policy, obs)
    dist = networks.parametric_action_distribution
    raw_action = dist.sample_no_postprocessing(logits, k[4])
    nudge = 0.1 * jax.random.normal(k[3], (B, T))
    data = brax_types.Transition(
        observation=obs,
        action=jnp.tanh(raw_action),
        reward=jax.random.normal(k[5], (B, T)),
        discount=(jax.random.uniform(k[6], (B, T)) > 0.2).astype(jnp.float32),
        next_observation=jnp.roll(obs, -1, axis=1),
        extras={
            "policy_extras": {
                "raw_action": raw_action,
                "log_prob": dist.log_prob(logits, raw_action) + nudge,
                "distribution_params": logits,
            },
            "state_extras": {
                "truncation": (jax.random.uniform(k[7], (B, T)) > 0.8).astype(jnp.float32)
            },
        },
    )
    return networks, params, normalizer, data


@pytest.mark.parametrize("unroll", [1, T])
def test_the_loss_is_brax_s(case, unroll):
    networks, params, normalizer, data = case
    ours = functools.partial(
        losses.ppo_loss, ppo_network=networks, entropy_cost=0.01, gae_unroll=unroll, **SETTINGS
    )
    brax = functools.partial(
        brax_losses.compute_ppo_loss, ppo_network=networks, entropy_cost=0.01, **SETTINGS
    )
    key = jax.random.PRNGKey(0)
    (loss, metrics), grads = jax.jit(jax.value_and_grad(ours, has_aux=True))(
        params, normalizer, data, key
    )
    (want, want_metrics), want_grads = jax.jit(jax.value_and_grad(brax, has_aux=True))(
        params, normalizer, data, key
    )
    assert np.isfinite(float(loss)) and float(abs(want)) > 1e-3  # a real, nonzero loss
    np.testing.assert_allclose(loss, want, rtol=1e-5, atol=1e-6)
    assert metrics.keys() == want_metrics.keys()
    for name in want_metrics:
        np.testing.assert_allclose(metrics[name], want_metrics[name], rtol=1e-5, atol=1e-6)
    for got, expected in zip(jax.tree.leaves(grads), jax.tree.leaves(want_grads), strict=True):
        np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-6)


def test_gae_by_hand():
    """One env, three steps, discount 0.5, lambda 1: the advantages are the discounted
    sums of TD errors, cut where the episode terminates (step 1) and where it is
    truncated (step 2 ends without a successor)."""
    rewards = jnp.asarray([[1.0], [2.0], [4.0]])
    values = jnp.asarray([[0.5], [1.0], [2.0]])
    termination = jnp.asarray([[0.0], [1.0], [0.0]])
    truncation = jnp.asarray([[0.0], [0.0], [1.0]])
    for unroll in (1, 3):
        vs, adv = losses.gae(
            truncation, termination, rewards, values, jnp.asarray([8.0]), 1.0, 0.5, unroll
        )
        # TD errors: step 0: 1 + 0.5 * 1.0 - 0.5 = 1; step 1 (terminal): 2 - 1 = 1;
        # step 2 (truncated): none. vs = V + the errors summed back: 0.5 + 1 + 0.5 * 1, ...
        np.testing.assert_allclose(vs[:, 0], [0.5 + 1.5, 1.0 + 1.0, 2.0])
        # advantage = r + 0.5 * vs(next) - V: step 0: 1 + 0.5 * 2 - 0.5; step 1: 2 - 1
        np.testing.assert_allclose(adv[:, 0], [1.0 + 0.5 * 2.0 - 0.5, 1.0, 0.0])
