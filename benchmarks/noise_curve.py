"""How a run's skill holds up under exploration noise: one checkpoint evaluated on its mode,
on its own sampled actions, and on samples whose std is capped (ppo.max_action_std's
distribution) or scaled (brax's `var_scale`), all at one mu on the same start states.

    python benchmarks/noise_curve.py RUN_DIR [--mu 0] [--episodes 256] [--caps 0.1,0.2,0.3,0.4]
                                     [--scales 0.25,0.5,0.75] [--out results/noise_curve.json]

The curriculum decides on the sampled episodes and skills are judged on the mode; a flip that
lands on its mode and falls when sampled stalls the curriculum. The curve says how much noise
the skill tolerates, and so which cap to try (`mjx-skills train --max-action-std`, or
`benchmarks/fork_run.py --set ppo.max_action_std=C` to try it on the same policy).
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

import jax
import jax.numpy as jnp
from throughput import comma_names, write_result  # benchmarks/, this script's folder

from mjx_skills import checkpoint, ppo
from mjx_skills.brax_parts import distribution
from mjx_skills.evaluate import load_run
from mjx_skills.train import RunDirError

RESULTS = pathlib.Path(__file__).parent / "results"


def noise_arms(caps: list[float], scales: list[float]) -> list[tuple[str, float | None]]:
    """(kind, value) per evaluation: the mode, the run's own noise, then each cap and scale."""
    return (
        [("mode", None), ("sampled", None)]
        + [("cap", c) for c in caps]
        + [("scale", s) for s in scales]
    )


def arm_distribution(kind: str, value: float | None, action_size: int, run_distribution):
    """The action distribution an arm samples from (the run's own for mode and sampled)."""
    if kind == "cap":
        return ppo.CappedTanhNormal(action_size, value)
    if kind == "scale":
        return distribution.NormalTanhDistribution(action_size, var_scale=value)
    return run_distribution


def noise_curve(run_dir: pathlib.Path, mu: float, episodes: int, caps, scales) -> dict:
    run, state, step = load_run(run_dir)
    rows = []
    for kind, value in noise_arms(caps, scales):
        dist = arm_distribution(
            kind, value, run.env.action_size, run.networks.parametric_action_distribution
        )
        networks = dataclasses.replace(run.networks, parametric_action_distribution=dist)
        evaluate = ppo.make_evaluator(run.env, networks, episodes, deterministic=kind == "mode")
        metrics = evaluate(state.params, state.normalizer, jnp.float32(mu), jax.random.PRNGKey(0))
        row = {"arm": kind, "value": value}
        row |= {k: round(float(v), 4) for k, v in jax.device_get(metrics).items()}
        print(row, flush=True)
        rows.append(row)
    return {
        "run": str(run_dir),
        "task": run.config.task,
        "task_options": dict(run.config.task_options),
        "config_max_action_std": run.config.ppo.max_action_std,
        "checkpoint": step,
        "mu": mu,
        "episodes": episodes,
        "seed": 0,
        "device": jax.devices()[0].device_kind,
        "command": "python benchmarks/noise_curve.py " + " ".join(sys.argv[1:]),
        "arms": rows,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=pathlib.Path)
    p.add_argument("--mu", type=float, default=0.0)
    p.add_argument("--episodes", type=int, default=256)
    p.add_argument("--caps", type=comma_names, default=["0.1", "0.2", "0.3", "0.4"])
    p.add_argument("--scales", type=comma_names, default=["0.25", "0.5", "0.75"])
    p.add_argument("--out", type=pathlib.Path, default=RESULTS / "noise_curve.json")
    a = p.parse_args()
    try:
        caps, scales = [float(c) for c in a.caps], [float(s) for s in a.scales]
        if not 0.0 <= a.mu <= 1.0 or a.episodes < 1 or min(caps + scales, default=1) <= 0:
            raise ValueError("--mu must be in [0, 1], --episodes >= 1, caps and scales > 0")
        result = noise_curve(a.run_dir, a.mu, a.episodes, caps, scales)
    except (checkpoint.CheckpointError, RunDirError, OSError, ValueError) as e:
        print(f"noise_curve.py: {str(e).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2) from None
    write_result(a.out, result)


if __name__ == "__main__":
    main()
