"""Fork a run at its newest (or best) checkpoint into a new run dir (mjx_skills/fork.py says
what a fork keeps and changes, and why):

  python benchmarks/fork_run.py SRC DST [--best] [--mu 0.3] [--task-option contact_cost=10]
                                        [--curriculum-retreat 3.0]
                                        [--curriculum-retreat-patience 5]
                                        [--curriculum-retreat-depth 3]
                                        [--set ppo.max_action_std=0.3]
                                        [--curriculum-metric landed_flip]
                                        [--curriculum-threshold 0.25]
                                        [--curriculum-window 4]
                                        [--seed 1] [--curriculum-restart]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import sys

from mjx_skills import checkpoint
from mjx_skills.cli import parse_task_option
from mjx_skills.fork import fork
from mjx_skills.train import RunDirError, load_run_config  # noqa: F401  (tests read configs here)


def main() -> None:
    from skills import add_set_argument  # here: skills.py imports this script's module

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("src", type=pathlib.Path, help="run dir with a checkpoint")
    parser.add_argument("dst", type=pathlib.Path, help="new run dir (must not exist)")
    parser.add_argument("--best", action="store_true", help="fork SRC's best/ checkpoint")
    parser.add_argument("--mu", type=float, help="curriculum mu to continue at, in [0, 1]")
    parser.add_argument("--task-option", type=parse_task_option, action="append", default=[])
    parser.add_argument(
        "--curriculum-retreat", type=float, metavar="R", help="step mu down below this return"
    )
    parser.add_argument(
        "--curriculum-retreat-patience", type=int, metavar="K", help="after K such windows in a row"
    )
    parser.add_argument(
        "--curriculum-retreat-depth",
        type=int,
        metavar="D",
        help="never more than D steps under the highest mu",
    )
    parser.add_argument(
        "--curriculum-metric", metavar="NAME", help="what the rule judges (return, success, a stat)"
    )
    parser.add_argument(
        "--curriculum-threshold", type=float, metavar="T", help="the rule's threshold, in its units"
    )
    parser.add_argument(
        "--curriculum-window",
        type=float,
        metavar="W",
        help="episodes each decision pools, in units of num_envs",
    )
    parser.add_argument(
        "--curriculum-restart",
        action=argparse.BooleanOptionalAction,
        help="whether a move of mu restarts the episodes in progress (default: the source's)",
    )
    parser.add_argument("--seed", type=int, help="draw the fork's randomness afresh from this seed")
    add_set_argument(parser, "a ppo.* or env.* field, e.g. ppo.max_action_std=0.3 (repeatable)")
    args = parser.parse_args()
    if args.dst.exists():  # checked here: a failed fork removes DST, so it must be new
        problem = f"{args.dst} exists; pick a new run dir"
    else:
        options = dict(args.task_option)
        try:
            started = fork(
                args.src,
                args.dst,
                args.mu,
                options,
                args.curriculum_retreat,
                args.best,
                args.curriculum_retreat_patience,
                args.curriculum_retreat_depth,
                dict(args.settings),
                args.curriculum_metric,
                args.curriculum_threshold,
                args.curriculum_window,
                args.seed,
                restart=args.curriculum_restart,
            )
            print(json.dumps(started))
            return
        except (checkpoint.CheckpointError, RunDirError, OSError, ValueError) as e:
            shutil.rmtree(args.dst, ignore_errors=True)
            problem = str(e).splitlines()[0] if str(e) else type(e).__name__
    print(f"fork_run.py: {problem}", file=sys.stderr)
    raise SystemExit(2)


if __name__ == "__main__":
    main()
