"""PPO and curriculum options through the jitted iteration: the curriculum's threshold,
window, retreat and metric, the entropy ramp, the action-std cap and the adaptive rate.

Each option that changes the iteration's graph compiles its own (tens of seconds on 2
cores); apart from test_training.py they compile on the other pytest-xdist worker while
that file trains its runs. They share the tiny config and its initial state (conftest.py).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import quiet

from mjx_skills import logs, ppo
from mjx_skills.brax_parts import networks as ppo_networks
from mjx_skills.config import override
from mjx_skills.tasks import get_task
from mjx_skills.train import Run, curriculum_row, train

# --- the curriculum ------------------------------------------------------------------------


def ending_in_the_first_iteration(run: Run, curriculum, **env_fields):
    """`run`'s initial state (on the host) with every episode 4 control steps from its time
    limit and begun at `curriculum`'s mu (only those count for a decision there), and the
    env-state fields given set: the first iteration ends every episode and decides."""
    state = jax.device_get(run.initial_state())
    n = run.config.ppo.num_envs
    env_state = state.env_state.replace(
        steps=jnp.full(n, run.env.task.episode_length - 4, jnp.int32),
        mu=jnp.full(n, curriculum.mu, jnp.float32),
        **env_fields,
    )
    return state.replace(env_state=env_state, curriculum=curriculum)


def test_curriculum_threshold_and_step_from_the_config(cfg):
    """--curriculum-threshold / --curriculum-step replace the task's R_bar and step in the
    curriculum state the jitted loop reads; unset, the task's stay."""
    task = Run.build(cfg).initial_state().curriculum
    spec = get_task(cfg.task).curriculum
    assert (float(task.threshold), float(task.step)) == pytest.approx((spec.threshold, spec.step))
    mine = override(cfg, curriculum_threshold=-2.5, curriculum_step=0.25)
    state = Run.build(mine).initial_state().curriculum
    assert (float(state.threshold), float(state.step)) == (-2.5, 0.25)
    assert float(state.mu) == 0.0


def test_curriculum_window_from_the_task_or_the_config(cfg):
    """The window (episodes per decision) is the task's unless the config sets one: the
    flips decide on each iteration's episodes, the others pool num_envs of them."""
    n = cfg.ppo.num_envs
    assert cfg.curriculum_min_episodes() == n  # locomotion: the default window, 1
    for flip in ("backflip", "barrel_roll"):
        assert override(cfg, task=flip).curriculum_min_episodes() == 1.0
    assert override(cfg, task="running_jump").curriculum_min_episodes() == n
    assert override(cfg, task="backflip", curriculum_window=2.0).curriculum_min_episodes() == 2 * n
    assert override(cfg, curriculum_window=0.0).curriculum_min_episodes() == 1.0


def test_curriculum_retreat_steps_mu_down_inside_the_iteration(cfg):
    """--curriculum-retreat reaches the jitted loop: a window of episodes whose mean is below
    it steps mu down by a step (here every return is: the retreat is set far above them)."""
    from mjx_skills.curricula import threshold

    run = Run.build(override(cfg, curriculum_threshold=2e9, curriculum_retreat=1e9))
    n = cfg.ppo.num_envs  # the window: one episode per env (locomotion's)
    state = ending_in_the_first_iteration(run, threshold.init(threshold=2e9, step=0.25, mu=0.5))
    start = jax.tree.map(np.array, state)  # a copy: the iteration donates its input
    state, metrics = run.iteration(ppo.shard_state(state, run.mesh))
    assert float(metrics["episodes"]) == n
    assert float(state.curriculum.mu) == 0.25
    assert int(state.curriculum.advances) == 0

    # a patient retreat (patience 3) with two failing windows behind it steps down on
    # this third one, and its row in metrics.jsonl shows the streak and the peak
    patient = threshold.init(threshold=2e9, step=0.25, mu=0.75, retreat_patience=3)
    patient = patient.replace(mu=jnp.float32(0.5))
    patient = patient.replace(retreat=patient.retreat.replace(failed_windows=jnp.int32(2)))
    state, _ = run.iteration(ppo.shard_state(start.replace(curriculum=patient), run.mesh))
    after = jax.device_get(state.curriculum)
    assert (float(after.mu), int(after.retreat.failed_windows)) == (0.25, 0)
    row = curriculum_row(run.env.task.curriculum, after)
    assert (row["mu"], row["retreat_failed_windows"], row["peak_mu"]) == (0.25, 0, 0.75)


def test_an_advance_restarts_the_episodes_in_progress_only_where_asked(cfg):
    """With curriculum_restart, the iteration whose window advances mu restarts every
    episode in progress at the new mu: the next window is played there from the next
    iteration on. Without it, the episodes that began in the rollout at the old mu play on
    (they would not count). Every env here ends its episode 4 steps into the rollout, so
    each is 12 steps into one begun at mu 0.5 when the decision to advance comes."""
    from mjx_skills.curricula import threshold

    n, unroll = cfg.ppo.num_envs, cfg.ppo.unroll_length

    home_root = np.asarray(Run.build(cfg).env.index.home_qpos)[:3]  # resets add no noise here

    def one_iteration(config):
        run = Run.build(config)
        every_window_passes = threshold.init(threshold=-2e9, step=0.25, mu=0.5)
        state = ending_in_the_first_iteration(run, every_window_passes)
        state, metrics = run.iteration(ppo.shard_state(state, run.mesh))
        assert float(metrics["episodes"]) == n and float(state.curriculum.mu) == 0.75
        return jax.device_get(state.env_state)

    assert cfg.curriculum_restart is False  # the default
    plain = one_iteration(cfg)
    np.testing.assert_array_equal(plain.mu, 0.5)
    np.testing.assert_array_equal(plain.steps, unroll - 4)
    restarted = one_iteration(override(cfg, curriculum_restart=True))
    np.testing.assert_array_equal(restarted.mu, 0.75)
    np.testing.assert_array_equal(restarted.steps, 0)
    np.testing.assert_array_equal(restarted.episode_return, 0.0)
    # a fresh episode, as a reset makes one: the trunk back at its home position
    np.testing.assert_allclose(restarted.physics.qpos[:, :3], np.tile(home_root, (n, 1)))
    assert not np.allclose(plain.physics.qpos[:, :3], np.tile(home_root, (n, 1)))


def test_restarting_on_an_advance_is_off_unless_asked_and_saved_runs_resume_without_it(cfg):
    """Off by default (it puts the envs back in phase: ppo.restart_stale_episodes), so a
    run saved before the option existed resumes as it trained; only a bool is taken."""
    from mjx_skills.config import TrainConfig

    assert TrainConfig().curriculum_restart is False
    saved = override(cfg, task="running_jump").to_dict()
    del saved["curriculum_restart"]
    assert TrainConfig.from_dict(saved).curriculum_restart is False
    with pytest.raises(ValueError, match="curriculum_restart must be true or false"):
        override(cfg, curriculum_restart=1).validate()


def test_the_curriculum_can_judge_the_success_rate_instead_of_the_return(cfg):
    """--curriculum-metric success: the jitted rule compares the window's success rate, not
    its mean return, with the threshold. Half the envs end a tracking episode within the
    tolerance: a threshold just under 1/2 advances mu and one just over it holds it, where
    the return (~100) would have advanced both."""
    from mjx_skills.curricula import threshold
    from mjx_skills.tasks import locomotion

    run = Run.build(override(cfg, curriculum_metric="success", curriculum_threshold=0.5))
    n = cfg.ppo.num_envs
    memory = locomotion.Memory(
        error_sum=jnp.where(jnp.arange(n) < n // 2, 0.0, 1e6),  # on target / far off it
        steps=jnp.full(n, 10 * locomotion.SETTLE_STEPS, jnp.int32),
    )
    start = ending_in_the_first_iteration(
        run,
        threshold.init(threshold=0.5, step=0.25, mu=0.5),
        memory=memory,
        episode_return=jnp.full(n, 100.0, jnp.float32),
    )
    start = jax.tree.map(np.array, start)  # the iteration donates its input: copy per call

    def decide(r_bar: float):
        s = start.replace(curriculum=start.curriculum.replace(threshold=jnp.float32(r_bar)))
        s, metrics = run.iteration(ppo.shard_state(jax.tree.map(np.array, s), run.mesh))
        return jax.device_get((s.curriculum, metrics))

    under, metrics = decide(0.49)
    assert (float(metrics["episodes"]), float(metrics["success_sum"])) == (n, n // 2)
    assert float(metrics["return_sum"]) / n > 99.0
    assert float(under.last_mean_return) == 0.5 and float(under.mu) == 0.75
    over, _ = decide(0.51)
    assert float(over.mu) == 0.5 and int(over.advances) == 0
    row = curriculum_row(run.env.task.curriculum, over, "success")
    assert row["curriculum_success"] == 0.5 and "curriculum_return" not in row


def test_gae_unroll_reaches_the_loss_and_is_validated():
    """The loss the update runs unrolls GAE as the config says (tests/test_losses.py: the
    same loss either way); a count outside 1..10000 is refused."""
    loss = ppo.make_loss_fn(None, ppo.PPOConfig(gae_unroll=20))
    assert loss.keywords["gae_unroll"] == 20
    assert ppo.make_loss_fn(None, ppo.PPOConfig()).keywords["gae_unroll"] == 1  # brax's scan
    for bad in (0, 10_001):
        with pytest.raises(ValueError, match="gae_unroll must be in 1..10000"):
            ppo.PPOConfig(gae_unroll=bad).validate()


def test_entropy_cost_follows_mu_when_a_final_one_is_set():
    fixed = ppo.PPOConfig(entropy_cost=1e-2)
    assert ppo.entropy_cost_at(fixed, jnp.float32(1.0)) == 1e-2
    ramp = dataclasses.replace(fixed, entropy_cost_final=2e-3)
    for mu, want in [(0.0, 1e-2), (0.5, 6e-3), (1.0, 2e-3)]:
        assert float(ppo.entropy_cost_at(ramp, jnp.float32(mu))) == pytest.approx(want)
    per_env = jnp.asarray([0.0, 1.0], jnp.float32)  # one mu per env: their mean
    assert float(ppo.entropy_cost_at(ramp, per_env)) == pytest.approx(6e-3)
    with pytest.raises(ValueError, match="entropy_cost_final"):
        dataclasses.replace(fixed, entropy_cost_final=-1.0).validate()


def test_entropy_cost_final_reaches_the_update(cfg, template):
    """At mu = 1 an iteration with entropy 1e-2 -> 0 updates the policy as one with a fixed
    entropy cost of 0 does, and not as the fixed 1e-2 of the same start does."""
    ramp = Run.build(override(cfg, **{"ppo.entropy_cost_final": 0.0}))
    fixed_zero = Run.build(override(cfg, **{"ppo.entropy_cost": 0.0}))
    fixed = Run.build(cfg)

    def policy_after(run):
        start = jax.tree.map(np.array, jax.device_get(template))  # a fresh copy: donated
        start = start.replace(curriculum=start.curriculum.replace(mu=np.float32(1.0)))
        state, metrics = run.iteration(ppo.shard_state(start, run.mesh))
        return jax.device_get(state.params.policy), float(metrics["loss/entropy_cost"])

    ramped, cost = policy_after(ramp)
    zero, zero_cost = policy_after(fixed_zero)
    default, default_cost = policy_after(fixed)
    assert (cost, zero_cost, default_cost) == (0.0, 0.0, pytest.approx(1e-2))
    for a, b in zip(jax.tree.leaves(ramped), jax.tree.leaves(zero), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)
    apart = max(
        float(np.abs(a - b).max())
        for a, b in zip(jax.tree.leaves(ramped), jax.tree.leaves(default), strict=True)
    )
    assert apart > 1e-6


def test_max_action_std_caps_the_noise_the_rollouts_and_the_update_see(cfg, template):
    """ppo.max_action_std 0.3: the policy's std is min(its std, 0.3) in the sampled actions
    and in the update (its reported max std), where the same start uncapped has stds above
    0.3; the mode, what skills are judged by, is the uncapped one."""
    cap = 0.3
    capped, plain = Run.build(override(cfg, **{"ppo.max_action_std": cap})), Run.build(cfg)
    state = jax.device_get(template)
    obs = state.env_state.obs
    logits = plain.networks.policy_network.apply(state.normalizer, state.params.policy, obs)
    uncapped_std = plain.networks.parametric_action_distribution.create_dist(logits).scale
    capped_dist = capped.networks.parametric_action_distribution
    assert float(uncapped_std.min()) > cap  # a fresh policy's stds are all ~0.69
    np.testing.assert_allclose(capped_dist.create_dist(logits).scale, cap)
    # a cap amid the stds keeps those under it as they are
    median = float(np.median(uncapped_std))
    amid = ppo.CappedTanhNormal(capped.env.action_size, median).create_dist(logits).scale
    assert float(uncapped_std.min()) < median < float(uncapped_std.max())
    np.testing.assert_allclose(amid, np.minimum(uncapped_std, median))
    np.testing.assert_array_equal(
        capped_dist.mode(logits), plain.networks.parametric_action_distribution.mode(logits)
    )
    # the rollouts sample with the capped std: the raw (pre-tanh) actions' spread
    make_policy = ppo_networks.make_inference_fn(capped.networks)
    policy = make_policy((state.normalizer, state.params.policy))
    keys = jax.random.split(jax.random.PRNGKey(0), 400)
    raw = jax.vmap(lambda k: policy(obs, k)[1]["raw_action"])(keys)
    loc = capped_dist.create_dist(logits).loc
    spread = np.sqrt(np.mean((np.asarray(raw) - np.asarray(loc)) ** 2, axis=0))
    assert float(spread.max()) < 1.2 * cap and float(spread.max()) > 0.8 * cap

    def max_std(run):
        start = jax.tree.map(np.array, state)  # a fresh copy: the iteration donates it
        _, metrics = run.iteration(ppo.shard_state(start, run.mesh))
        return float(metrics["loss/policy_dist_max_std"])

    assert max_std(capped) <= cap + 1e-6 < max_std(plain)


def test_a_cap_from_a_mu_holds_exactly_from_it(cfg, template):
    """ppo.max_action_std_from_mu 0.22: training samples and updates with brax's own std
    a step below and with the cap from mu 0.22 on, as the curriculum reaches it (11 float32
    steps of 0.02, 0.21999997; one compiled iteration: mu is data); evaluations, judged at
    the target mu, sample under the cap."""
    cap, from_mu = 0.3, 0.22
    below, at = np.float32(0.0), np.float32(0.0)
    for _ in range(11):
        below, at = at, np.float32(at + np.float32(0.02))
    assert at < np.float32(from_mu)  # the sum falls short of the decimal
    late = Run.build(
        override(cfg, **{"ppo.max_action_std": cap, "ppo.max_action_std_from_mu": from_mu})
    )
    state = jax.device_get(template)
    logits = late.networks.policy_network.apply(
        state.normalizer, state.params.policy, state.env_state.obs
    )

    def std_at(mu):
        nets = ppo.networks_at(late.networks, late.config.ppo, jnp.float32(mu))
        return nets.parametric_action_distribution.create_dist(logits).scale

    assert float(std_at(below).min()) > cap  # a fresh policy's stds are ~0.69
    np.testing.assert_allclose(std_at(at), cap)
    np.testing.assert_allclose(
        late.networks.parametric_action_distribution.create_dist(logits).scale, cap
    )

    def max_std(mu):
        start = jax.tree.map(np.array, state)  # a fresh copy: the iteration donates it
        curriculum = start.curriculum.replace(mu=np.full_like(start.curriculum.mu, mu))
        _, metrics = late.iteration(
            ppo.shard_state(start.replace(curriculum=curriculum), late.mesh)
        )
        return float(metrics["loss/policy_dist_max_std"])

    assert max_std(at) <= cap + 1e-6 < max_std(below)


@pytest.mark.parametrize("retreat", [0.85, 9.0, float("inf")])
def test_curriculum_retreat_must_be_below_r_bar(cfg, retreat):
    with pytest.raises(ValueError, match="curriculum retreat must be finite and below R_bar"):
        override(cfg, task="running_jump", curriculum_retreat=retreat).validate()
    override(cfg, task="running_jump", curriculum_retreat=0.84).validate()  # success, 0.85


def test_curriculum_retreat_is_judged_in_the_metrics_units(cfg):
    """Judging the landed share, R_bar and the retreat are shares: the error names it."""
    judged = override(
        cfg, task="wall_backflip", curriculum_metric="landed_flip", curriculum_threshold=0.25
    )
    with pytest.raises(ValueError, match=r"below R_bar \(0.25 landed_flip\), got 0.3"):
        override(judged, curriculum_retreat=0.3).validate()
    override(judged, curriculum_retreat=0.1).validate()


# --- the adaptive learning rate ---------------------------------------------------------


@pytest.mark.parametrize(
    "kl, factor",
    [(0.05, 1 / ppo.LR_FACTOR), (0.001, ppo.LR_FACTOR), (0.01, 1.0), (0.019, 1.0), (0.0051, 1.0)],
)
def test_the_adaptive_rate_falls_above_twice_the_target_kl_and_rises_below_half(kl, factor):
    rate = ppo.adapt_learning_rate(jnp.float32(1e-3), jnp.float32(kl), desired_kl=0.01)
    assert float(rate) == pytest.approx(1e-3 * factor, rel=1e-6)


def test_the_adaptive_rate_stays_within_its_range():
    low, high = ppo.LR_RANGE
    rate = ppo.adapt_learning_rate(jnp.float32(high), jnp.float32(0.0), 0.01)
    assert float(rate) == pytest.approx(high)
    rate = ppo.adapt_learning_rate(jnp.float32(low), jnp.float32(1.0), 0.01)
    assert float(rate) == pytest.approx(low)


def _sgd_on_a_toy_loss(cfg: ppo.PPOConfig, kl: float):
    """`ppo.sgd` on a quadratic loss whose every minibatch reports KL `kl`."""
    from jax.sharding import PartitionSpec as P

    optimizer = ppo.make_optimizer(cfg)
    params = {"w": jnp.ones(3)}

    def loss_fn(params, normalizer, minibatch, key):
        loss = jnp.sum(jnp.square(params["w"] - minibatch["x"].mean(axis=0)))
        return loss, {"kl_mean": minibatch["kl"].mean()}

    data = {"x": jnp.zeros((8, 3)), "kl": jnp.full((8,), kl)}

    def run(params, opt_state, data, key):
        return ppo.sgd(loss_fn, optimizer, params, opt_state, None, data, key, cfg)

    mesh = ppo.make_mesh(jax.devices()[:1])
    sharded = jax.shard_map(run, mesh=mesh, in_specs=P(), out_specs=P(), check_vma=False)
    return jax.jit(sharded)(params, optimizer.init(params), data, jax.random.key(0))


@pytest.mark.parametrize("kl, factor", [(0.001, ppo.LR_FACTOR), (0.05, 1 / ppo.LR_FACTOR)])
def test_sgd_adapts_the_rate_after_every_minibatch(kl, factor):
    """4 minibatches x 2 epochs: 8 steps, each at the rate the previous one left."""
    cfg = ppo.PPOConfig(num_envs=8, num_minibatches=4, num_epochs=2, desired_kl=0.01)
    _, opt_state, metrics = _sgd_on_a_toy_loss(cfg, kl)
    rates = cfg.learning_rate * factor ** np.arange(8)
    assert float(opt_state.hyperparams["learning_rate"]) == pytest.approx(rates[-1] * factor)
    assert float(metrics["learning_rate"]) == pytest.approx(rates.mean(), rel=1e-5)


def test_a_fixed_rate_keeps_plain_adam_state():
    """desired_kl = 0 (the default): no rate in the optimizer state, so the checkpoints
    of runs made before the adaptive rate existed still restore."""
    cfg = ppo.PPOConfig(num_envs=8, num_minibatches=4, num_epochs=2)
    _, opt_state, metrics = _sgd_on_a_toy_loss(cfg, 0.001)
    assert not hasattr(opt_state, "hyperparams") and "learning_rate" not in metrics


def test_training_logs_the_adaptive_rate(cfg, tmp_path):
    """Through the real PPO loss (its `kl_mean`) and the jitted iteration."""
    adaptive = override(
        cfg, total_steps=2 * cfg.ppo.env_steps_per_iteration, **{"ppo.desired_kl": 0.01}
    )
    row = train(adaptive, tmp_path, say=quiet)
    low, high = ppo.LR_RANGE
    rates = [r["loss/learning_rate"] for r in logs.read_metrics(tmp_path)]
    assert len(rates) == 2 and all(low <= r <= high for r in rates), rates
    assert rates[0] != pytest.approx(cfg.ppo.learning_rate), rates  # it moved
    assert np.isfinite(row["loss/kl_mean"])
