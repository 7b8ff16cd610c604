"""The threshold rule (curricula/threshold.py): when mu advances, by how much, and where it
stops; eagerly and under jit, for a scalar mu and for one mu per env."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from bench_scripts import benchmark_script

from mjx_skills.curricula import threshold

THRESHOLD = 3.0
STEP = 0.05
f32 = np.float32
JIT_ADVANCE = jax.jit(threshold.advance)


@pytest.fixture(params=["eager", "jit"])
def advance(request):
    return threshold.advance if request.param == "eager" else JIT_ADVANCE


def _call(advance, state, mean_return, episodes, min_episodes=1.0, retreat_below=None):
    """Advance on `episodes` episodes whose returns average `mean_return` (float32 exact)."""
    episodes = f32(episodes)
    return advance(
        state,
        jnp.asarray(f32(mean_return) * episodes),
        jnp.asarray(episodes),
        min_episodes,
        retreat_below,
    )


def test_init():
    s = threshold.init(THRESHOLD, STEP, mu=0.25)
    assert float(s.mu) == pytest.approx(0.25)
    assert s.mu.dtype == jnp.float32 and s.mu.shape == ()
    assert float(s.step) == pytest.approx(STEP)
    assert float(s.threshold) == THRESHOLD
    assert int(s.advances) == 0 and s.advances.dtype == jnp.int32
    assert np.isnan(float(s.last_mean_return))
    assert float(s.last_episodes) == 0.0


@pytest.mark.parametrize("mu", [-0.01, 1.01, float("nan")])
def test_init_rejects_mu_outside_unit_interval(mu):
    with pytest.raises(ValueError, match="mu"):
        threshold.init(THRESHOLD, STEP, mu=mu)


@pytest.mark.parametrize("mu", [0.0, 1.0])
def test_init_accepts_mu_bounds(mu):
    assert float(threshold.init(THRESHOLD, STEP, mu=mu).mu) == mu


@pytest.mark.parametrize("step", [0.0, -0.05, float("nan")])
def test_init_rejects_non_positive_step(step):
    with pytest.raises(ValueError, match="step"):
        threshold.init(THRESHOLD, step)


@pytest.mark.parametrize("episodes", [1, 4, 37])
def test_above_threshold_advances_by_exactly_step(advance, episodes):
    s = threshold.init(THRESHOLD, STEP, mu=0.3)
    just_above = np.nextafter(f32(THRESHOLD), f32(np.inf))
    s2 = _call(advance, s, just_above, episodes)
    assert float(s2.mu) == f32(0.3) + f32(STEP)
    assert int(s2.advances) == 1
    assert float(s2.last_mean_return) == pytest.approx(float(just_above))
    assert float(s2.last_episodes) == 0.0  # decided: the next window starts empty


@pytest.mark.parametrize("mean_return", [THRESHOLD, THRESHOLD - 1e-3, -10.0])
def test_at_or_below_threshold_does_not_advance(advance, mean_return):
    s = threshold.init(THRESHOLD, STEP, mu=0.3)
    s2 = _call(advance, s, mean_return, 4)
    assert float(s2.mu) == float(s.mu)
    assert int(s2.advances) == 0
    assert float(s2.last_mean_return) == pytest.approx(mean_return)
    assert float(s2.last_episodes) == 0.0


def test_no_episodes_changes_nothing(advance):
    s = _call(advance, threshold.init(THRESHOLD, STEP, mu=0.3), 2.0, 5)  # a known last mean
    # No episode finished: even a huge return sum must not count.
    s2 = advance(s, jnp.float32(1e6), jnp.float32(0.0))
    assert float(s2.mu) == float(s.mu)
    assert int(s2.advances) == int(s.advances) == 0
    assert float(s2.last_mean_return) == pytest.approx(2.0)
    assert float(s2.last_episodes) == 0.0
    # From init, the NaN "no decision yet" stays NaN.
    s3 = advance(threshold.init(THRESHOLD, STEP), jnp.float32(0.0), jnp.float32(0.0))
    assert np.isnan(float(s3.last_mean_return))
    assert float(s3.mu) == 0.0


def test_mu_never_passes_one(advance):
    s = threshold.init(THRESHOLD, STEP, mu=0.98)
    s = _call(advance, s, 10.0, 4)
    assert float(s.mu) == 1.0
    assert int(s.advances) == 1
    for _ in range(3):
        s = _call(advance, s, 10.0, 4)
        assert float(s.mu) == 1.0
        assert int(s.advances) == 1  # stops counting at the top
        assert float(s.last_mean_return) == pytest.approx(10.0)


def test_full_schedule_takes_one_over_step_advances(advance):
    s = threshold.init(THRESHOLD, STEP)
    mus = []
    for _ in range(25):
        s = _call(advance, s, 4.0, 8)
        mus.append(float(s.mu))
    assert np.all(np.diff(mus) >= 0) and max(mus) == 1.0
    assert int(s.advances) == round(1 / STEP)
    assert mus[0] == pytest.approx(STEP)


@pytest.mark.parametrize("step", [0.02, 0.01, 0.03, 0.1])
def test_the_last_step_lands_on_one_exactly(advance, step):
    """Summed in float32, fifty steps of 0.02 come to 0.999997; mu = 1 is where a task's
    help is gone, so the climb must end on 1.0 itself, after ceil(1 / step) advances."""
    s = threshold.init(THRESHOLD, step)
    for _ in range(200):
        s = _call(advance, s, 10.0, 4)
    assert float(s.mu) == 1.0
    assert int(s.advances) == int(np.ceil(1 / f32(step) - 1e-3))


def test_per_env_mu(advance):
    s = threshold.init(THRESHOLD, STEP)
    mu = jnp.array([0.0, 0.5, 0.97, 1.0], jnp.float32)
    s = s.replace(mu=mu)
    s2 = _call(advance, s, 5.0, 6)
    assert s2.mu.shape == (4,)
    np.testing.assert_array_equal(
        np.asarray(s2.mu), np.minimum(f32(1.0), np.asarray(mu) + f32(STEP))
    )
    assert int(s2.advances) == 1
    # Below threshold: all stay.
    s3 = _call(advance, s2, 1.0, 6)
    np.testing.assert_array_equal(np.asarray(s3.mu), np.asarray(s2.mu))
    # All at 1: no further advance counted.
    s4 = _call(advance, s.replace(mu=jnp.ones(4, jnp.float32)), 5.0, 6)
    np.testing.assert_array_equal(np.asarray(s4.mu), np.ones(4, np.float32))
    assert int(s4.advances) == 0


def test_jit_matches_eager():
    s = threshold.init(THRESHOLD, STEP, mu=0.4)
    for rs, n in [(13.0, 4.0), (0.0, 0.0), (2.0, 1.0), (100.0, 3.0)]:
        a = threshold.advance(s, jnp.float32(rs), jnp.float32(n))
        b = JIT_ADVANCE(s, jnp.float32(rs), jnp.float32(n))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        s = b
    assert int(s.advances) == 2


def test_window_pools_episodes_until_it_is_full(advance):
    s = threshold.init(THRESHOLD, STEP, mu=0.3)
    s = _call(advance, s, 5.0, 4, min_episodes=10)  # 4 of 10: no decision yet
    assert float(s.mu) == f32(0.3) and float(s.last_episodes) == 4
    s = _call(advance, s, 5.0, 4, min_episodes=10)  # 8 of 10
    assert float(s.mu) == f32(0.3) and float(s.last_episodes) == 8
    assert float(s.last_mean_return) == pytest.approx(5.0)
    s = _call(advance, s, 0.0, 4, min_episodes=10)  # 12: mean (20 + 20 + 0) / 12 = 3.33
    assert float(s.last_mean_return) == pytest.approx(40.0 / 12.0)
    assert float(s.mu) == f32(0.3) + f32(STEP) and int(s.advances) == 1
    assert float(s.last_episodes) == 0.0  # the next window starts empty
    s = _call(advance, s, 10.0, 9, min_episodes=10)  # a new window: not full yet
    assert int(s.advances) == 1 and float(s.last_episodes) == 9
    assert float(s.last_mean_return) == pytest.approx(10.0)


def test_window_sees_the_falls_that_one_iteration_misses(advance):
    """In-phase envs: the falls end in one iteration, the survivors in a later one. One
    iteration's mean of the survivors passes R_bar; the window's mean of all does not."""
    falls, survivors = (0.0, 6), (5.0, 6)  # (mean return, episodes)
    per_iteration = _call(advance, threshold.init(THRESHOLD, STEP), *falls)
    per_iteration = _call(advance, per_iteration, *survivors)
    assert int(per_iteration.advances) == 1
    pooled = _call(advance, threshold.init(THRESHOLD, STEP), *falls, min_episodes=12)
    pooled = _call(advance, pooled, *survivors, min_episodes=12)
    assert float(pooled.last_mean_return) == pytest.approx(2.5)  # decided, below 3.0
    assert int(pooled.advances) == 0 and float(pooled.last_episodes) == 0.0


def test_window_waits_through_iterations_without_episodes(advance):
    s = _call(advance, threshold.init(THRESHOLD, STEP), 4.0, 3, min_episodes=6)
    s = advance(s, jnp.float32(1e6), jnp.float32(0.0), 6.0)  # none finished: nothing counts
    assert float(s.last_episodes) == 3 and float(s.last_mean_return) == pytest.approx(4.0)
    s = _call(advance, s, 4.0, 3, min_episodes=6)
    assert int(s.advances) == 1


RETREAT = 1.0


@pytest.mark.parametrize("episodes", [1, 7])
def test_below_the_retreat_steps_back_by_exactly_step(advance, episodes):
    s = threshold.init(THRESHOLD, STEP, mu=0.3)
    just_below = np.nextafter(f32(RETREAT), f32(-np.inf))
    s2 = _call(advance, s, just_below, episodes, retreat_below=RETREAT)
    assert float(s2.mu) == f32(0.3) - f32(STEP)
    assert int(s2.advances) == 0  # counts advances only
    assert float(s2.last_episodes) == 0.0


@pytest.mark.parametrize("mean_return", [RETREAT, 2.0, THRESHOLD])
def test_between_retreat_and_threshold_mu_stays(advance, mean_return):
    s = threshold.init(THRESHOLD, STEP, mu=0.3)
    s2 = _call(advance, s, mean_return, 4, retreat_below=RETREAT)
    assert float(s2.mu) == f32(0.3)


def test_without_a_retreat_mu_never_goes_down(advance):
    s = _call(advance, threshold.init(THRESHOLD, STEP, mu=0.3), -50.0, 4)
    assert float(s.mu) == f32(0.3)


def test_retreat_waits_for_a_full_window_and_stops_at_zero(advance):
    s = threshold.init(THRESHOLD, STEP, mu=0.06)
    s = _call(advance, s, -3.0, 4, min_episodes=8, retreat_below=RETREAT)  # half a window
    assert float(s.mu) == f32(0.06)
    s = _call(advance, s, -3.0, 4, min_episodes=8, retreat_below=RETREAT)
    assert float(s.mu) == pytest.approx(0.06 - STEP)
    for _ in range(3):
        s = _call(advance, s, -3.0, 8, min_episodes=8, retreat_below=RETREAT)
    assert float(s.mu) == 0.0
    # a policy that recovers climbs again from there
    s = _call(advance, s, 5.0, 8, min_episodes=8, retreat_below=RETREAT)
    assert float(s.mu) == pytest.approx(STEP) and int(s.advances) == 1


def test_retreat_per_env_mu(advance):
    s = threshold.init(THRESHOLD, STEP).replace(mu=jnp.array([0.0, 0.02, 0.5, 1.0], jnp.float32))
    s2 = _call(advance, s, -1.0, 6, retreat_below=RETREAT)
    np.testing.assert_array_equal(
        np.asarray(s2.mu), np.maximum(f32(0.0), np.asarray(s.mu) - f32(STEP))
    )


# --- a patient retreat -----------------------------------------------------------------


def _climbed(patience=None, depth=None, advances=6):
    """A patient state that has climbed `advances` steps from 0 (peak = its mu)."""
    s = threshold.init(THRESHOLD, STEP, retreat_patience=patience, retreat_depth=depth)
    for _ in range(advances):
        s = _call(threshold.advance, s, 5.0, 4, retreat_below=RETREAT)
    return s


def test_a_patient_retreat_is_only_in_the_state_of_runs_that_ask_for_one():
    """Every other run's state has the fields it had before the patient retreat came, and
    none more (a field of None changes the saved tree: older checkpoints would not restore)."""
    plain = threshold.init(THRESHOLD, STEP)
    names = [p[0].name for p, _ in jax.tree_util.tree_flatten_with_path(plain)[0]]
    assert names == ["mu", "step", "threshold", "advances", "last_mean_return", "last_episodes"]
    assert threshold.patient_retreat(plain) is None
    r = threshold.init(THRESHOLD, STEP, mu=0.4, retreat_patience=3).retreat
    assert (int(r.patience), float(r.depth), int(r.failed_windows)) == (3, np.inf, 0)
    assert float(r.peak_mu) == pytest.approx(0.4)
    r = threshold.init(THRESHOLD, STEP, retreat_depth=2).retreat
    assert (int(r.patience), float(r.depth)) == (1, 2.0)
    for bad in ({"retreat_patience": 0}, {"retreat_depth": 0}):
        with pytest.raises(ValueError, match="retreat"):
            threshold.init(THRESHOLD, STEP, **bad)


def test_patience_steps_down_only_after_that_many_failing_windows_in_a_row(advance):
    s = _climbed(patience=3)
    top = float(s.mu)
    assert top == pytest.approx(6 * STEP) and float(s.retreat.peak_mu) == top
    for n in (1, 2):
        s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)
        assert (float(s.mu), int(s.retreat.failed_windows)) == (top, n)
    s = _call(advance, s, 2.0, 4, retreat_below=RETREAT)  # between: the streak is broken
    assert (float(s.mu), int(s.retreat.failed_windows)) == (top, 0)
    for _ in range(2):
        s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)
    assert float(s.mu) == top
    s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)  # the third in a row
    assert float(s.mu) == f32(top) - f32(STEP)
    assert int(s.retreat.failed_windows) == 0  # and the count starts again
    assert float(s.retreat.peak_mu) == top  # the peak stays where it was


def test_a_half_window_is_no_failing_window(advance):
    s = _climbed(patience=2)
    top = float(s.mu)
    for _ in range(3):  # three half windows: one decision
        s = _call(advance, s, -3.0, 4, min_episodes=8, retreat_below=RETREAT)
    assert (float(s.mu), int(s.retreat.failed_windows)) == (top, 1)
    s = _call(advance, s, -3.0, 4, min_episodes=8, retreat_below=RETREAT)
    assert float(s.mu) == pytest.approx(top - STEP)


def test_depth_stops_the_retreat_that_many_steps_under_the_peak(advance):
    s = _climbed(depth=2)
    top = float(s.mu)
    for _ in range(5):
        s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)
    assert float(s.mu) == pytest.approx(top - 2 * STEP)
    # a policy that recovers climbs from there, and a new peak moves the floor up
    for _ in range(4):
        s = _call(advance, s, 5.0, 4, retreat_below=RETREAT)
    assert float(s.retreat.peak_mu) == pytest.approx(top + 2 * STEP)
    for _ in range(5):
        s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)
    assert float(s.mu) == pytest.approx(top)


def test_a_mu_already_under_the_floor_is_not_raised(advance):
    s = _climbed(depth=1).replace(mu=jnp.float32(0.0))  # e.g. forked down to no obstacle
    s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)
    assert float(s.mu) == 0.0


def test_patience_1_without_depth_is_the_plain_retreat(advance):
    plain = threshold.init(THRESHOLD, STEP)
    patient = threshold.init(THRESHOLD, STEP, retreat_patience=1)
    for mean in (5.0, 5.0, -3.0, 2.0, -3.0, -3.0, -3.0):
        plain = _call(advance, plain, mean, 4, retreat_below=RETREAT)
        patient = _call(advance, patient, mean, 4, retreat_below=RETREAT)
        assert float(patient.mu) == float(plain.mu)
    assert float(plain.mu) == 0.0


def test_a_patient_retreat_added_later_starts_afresh_where_the_state_is(advance):
    """with_patient_retreat (fork_run's): the six fields kept, no failing window yet, the
    peak at the current mu; it then steps down after `patience` failing windows."""
    plain = _climbed()
    s = threshold.with_patient_retreat(plain, patience=2, depth=None)
    for name in ("mu", "step", "threshold", "advances", "last_mean_return", "last_episodes"):
        assert float(getattr(s, name)) == float(getattr(plain, name)), name
    r = s.retreat
    assert (int(r.patience), float(r.depth), int(r.failed_windows)) == (2, np.inf, 0)
    assert float(r.peak_mu) == float(plain.mu)
    again = threshold.with_patient_retreat(s.replace(retreat=r.replace(failed_windows=1)), 3, 1)
    assert (int(again.retreat.patience), int(again.retreat.failed_windows)) == (3, 0)
    s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)
    assert float(s.mu) == float(plain.mu)
    s = _call(advance, s, -3.0, 4, retreat_below=RETREAT)
    assert float(s.mu) == f32(plain.mu) - f32(STEP)
    with pytest.raises(ValueError, match="patience"):
        threshold.with_patient_retreat(plain, patience=0, depth=None)


def test_the_skills_benchmark_counts_mu_1_with_the_rules_tolerance():
    """benchmarks/skills.py's milestones: a run that stopped at 0.999997 (fifty float32
    steps of 0.02, before the rule landed on 1.0) reached mu = 1; one at 0.98 did not."""
    milestones = benchmark_script("skills").milestones
    rows = [
        {"mu": mu, "iteration": i, "wall_s": 60.0 * i}
        for i, mu in enumerate([0.0, 0.02, 0.98, 0.999997, 1.0])
    ]
    got = milestones(rows)
    assert got["mu_first_step"] == {"iteration": 1, "minutes": 1.0}
    assert got["mu_1"] == {"iteration": 3, "minutes": 3.0}
    assert milestones(rows[:3])["mu_1"] is None


def test_the_skills_benchmark_records_the_first_iteration_at_each_mark_reached():
    """benchmarks/skills.py's milestones_at: the first iteration at or past each mark,
    with the rule's float32 tolerance (0.29999998 is 0.3), and no entry for a mark never
    reached."""
    milestones_at = benchmark_script("skills").milestones_at
    rows = [
        {"mu": mu, "iteration": i, "wall_s": 30.0 * i}
        for i, mu in enumerate([0.0, 0.28, 0.29999998, 0.52, 0.5, 0.62])
    ]
    got = milestones_at(rows, marks=(0.3, 0.5, 0.6, 0.9))
    assert got == {
        "mu_0.3": {"iteration": 2, "minutes": 1.0},
        "mu_0.5": {"iteration": 3, "minutes": 1.5},
        "mu_0.6": {"iteration": 5, "minutes": 2.5},
    }


@pytest.mark.parametrize("mode", ["running", "curriculum"])
def test_a_wall_step_after_a_long_hold_reaches_the_policy_as_a_step_of_its_range(mode):
    """ppo.command_normalization: held at 45 deg for many rollouts, the wall angle's
    running std sits at the normaliser's floor and the first 2.25-deg step (mu 0.20 ->
    0.22) arrives as ~3.9 std; scaled by the curriculum's range (45 -> 90 deg, mid 67.5)
    it arrives as 0.1, and the other features keep their running statistics."""
    from mjx_skills import ppo
    from mjx_skills.brax_parts import running_statistics
    from mjx_skills.env import Env, EnvConfig
    from mjx_skills.tasks import get_task

    task = get_task("wall_backflip", {})
    env = Env(task, EnvConfig().for_task(task))
    cfg = ppo.PPOConfig(command_normalization=mode)
    size = env.observation_size
    stats = ppo.with_command_scale(
        running_statistics.init_state(jax.ShapeDtypeStruct((size,), jnp.float32)), env, cfg
    )
    held = np.random.default_rng(0).normal(size=(64, size)).astype(np.float32)
    held[:, -2:] = [np.deg2rad(45.0), 1.0]  # the wall and its full help, as at mu <= 0.2
    for _ in range(20):
        stats = ppo.with_command_scale(
            running_statistics.update(stats, jnp.asarray(held), std_min_value=ppo.OBS_STD_MIN),
            env,
            cfg,
        )
    stepped = held[:1].copy()
    stepped[0, -2] = np.deg2rad(47.25)
    seen = np.asarray(running_statistics.normalize(jnp.asarray(stepped), stats))
    before = np.asarray(running_statistics.normalize(jnp.asarray(held[:1]), stats))
    shift = float(seen[0, -2] - before[0, -2])
    assert shift == pytest.approx(3.93 if mode == "running" else 0.1, rel=0.02)
    assert float(stats.std[0]) == pytest.approx(float(held[:, 0].std()), rel=0.05)
    with pytest.raises(ValueError, match="command_normalization must be one of"):
        ppo.PPOConfig(command_normalization="none").validate()
