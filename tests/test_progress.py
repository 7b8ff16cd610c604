"""The progress line's end: the run's last iteration, or the one its time limit reaches."""

import pytest

from mjx_skills.progress import Progress, expected_end

# 100 iterations of 1000 env steps done at 10,000 env steps/s: 0.1 s an iteration
ROW = {"iteration": 100, "env_steps": 100_000, "steps_per_s": 10_000.0, "total_iterations": 1000}


@pytest.mark.parametrize(
    "time_left_s, end",
    [
        (None, (1000, 90.0)),  # no limit: the step budget's end
        (30.0, (400, 30.0)),  # the limit comes first: 300 more iterations
        (1e6, (1000, 90.0)),  # the budget comes first
        (-1.0, (100, 0.0)),  # past the limit: it stops at this iteration
    ],
)
def test_expected_end_is_the_budget_or_the_time_limit_whichever_comes_first(time_left_s, end):
    total, eta = expected_end(ROW | {"time_left_s": time_left_s})
    assert (total, eta) == (end[0], pytest.approx(end[1]))


def test_the_plain_progress_line_counts_to_the_time_limit(capsys):
    with Progress(enabled=True) as progress:
        progress.update(ROW | {"time_left_s": 30.0, "mu": 0.5, "curriculum_value": 1.0})
    line = capsys.readouterr().err.strip()
    assert line.startswith("[100/400] 100,000 steps") and line.endswith("ETA 30s"), line
