"""`mjx-skills`: the command line.

    mjx-skills train TASK [--preset cpu|gpu|flip|tiny] [--num-envs N] [--steps N]
                    [--task-option NAME=VALUE] [--recipe NAME|FILE] ...
    mjx-skills train --resume RUN_DIR [--steps N]
    mjx-skills eval RUN_DIR [--mu 1.0] [--episodes 1000] [--best] [--stochastic]
    mjx-skills tasks [--json]
    mjx-skills sweep TASK --obs full,reduced --net small,large [--seeds N] [--steps N]
                     [--first-seed K]
    mjx-skills plot RUN_OR_SWEEP_DIR... --out FILE.png [--x env_steps|wall_s]
                    [--y curriculum|return|success|METRIC] [--log-y]
    mjx-skills render RUN_DIR --out FILE.mp4|.gif [--mu 1.0] [--episodes N] [--sheet FILE.png]
        [--stochastic] [--seed S]

Bad input gets one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    """One line on bad input, and no abbreviated flags: argparse would read
    `--entropy-cost 1e-3` as `--entropy-cost-final 1e-3` and train the wrong run."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **{"allow_abbrev": False, **kwargs})

    def error(self, message: str):  # one line instead of usage + message
        raise UsageError(message)


def _positive_int(text: str, most: int = 10**15) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if not 1 <= value <= most:
        raise argparse.ArgumentTypeError(f"expected an integer in 1..{most}, got {text!r}")
    return value


def _count(most: int):
    """A positive integer of at most `most` (seeds, episodes, devices)."""
    return lambda text: _positive_int(text, most)


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def _seed(text: str) -> int:
    """A seed JAX's PRNGKey takes on every platform (a larger one overflows it)."""
    value = _nonneg_int(text)
    if value >= 2**31:
        raise argparse.ArgumentTypeError(f"seed must be below 2^31, got {text!r}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


# config.PRESETS' names, spelled out so that parsing imports no JAX (test_cli checks they match)
PRESET_NAMES = ("cpu", "flip", "gpu", "tiny")
ENTROPY_COST = 0.01  # PPOConfig's default, for the help text (likewise checked)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjx-skills", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    t = sub.add_parser("train", help="train a task (or continue a run with --resume)")
    t.add_argument("task", nargs="?", help="task name (see `mjx-skills tasks`)")
    t.add_argument("--preset", choices=PRESET_NAMES, help="defaults: cpu or gpu by device")
    t.add_argument("--num-envs", type=_positive_int, dest="num_envs")
    t.add_argument("--steps", type=_positive_int, help="total env steps")
    t.add_argument("--obs", choices=("full", "reduced"))
    t.add_argument("--net", help="small (128x128), large (256x256) or sizes like 512,256")
    t.add_argument("--seed", type=_seed)
    t.add_argument("--run-dir", type=pathlib.Path, dest="run_dir")
    t.add_argument("--resume", type=pathlib.Path, metavar="RUN_DIR", help="continue this run")
    t.add_argument("--impl", choices=("jax", "warp"), help="MJX implementation")
    t.add_argument("--unroll-length", type=_positive_int, dest="unroll_length")
    t.add_argument("--minibatches", type=_positive_int)
    t.add_argument("--epochs", type=_positive_int)
    t.add_argument("--learning-rate", type=_finite_float, dest="learning_rate")
    t.add_argument(
        "--desired-kl",
        type=_finite_float,
        dest="desired_kl",
        help="adapt the learning rate to this KL per minibatch (0: fixed rate)",
    )
    t.add_argument(
        "--entropy-cost",
        type=_finite_float,
        dest="entropy_cost",
        help=f"entropy cost (at mu = 0 with --entropy-cost-final; default {ENTROPY_COST:g})",
    )
    t.add_argument(
        "--entropy-cost-final",
        type=_finite_float,
        dest="entropy_cost_final",
        help="entropy cost at mu = 1, linear in mu from the fixed one (default: fixed)",
    )
    t.add_argument(
        "--max-action-std",
        type=_finite_float,
        dest="max_action_std",
        help="cap on the exploration noise's std per action (default: the task's, in "
        "`mjx-skills tasks`, else uncapped; 100 lifts a task's)",
    )
    t.add_argument(
        "--max-action-std-from-mu",
        type=_finite_float,
        dest="max_action_std_from_mu",
        help="curriculum value from which the cap holds in training (default 0: throughout)",
    )
    t.add_argument("--eval-every", type=_nonneg_int, dest="eval_every", help="iterations")
    t.add_argument("--checkpoint-every", type=_positive_int, dest="checkpoint_every")
    t.add_argument("--filter-cutoff", type=_finite_float, dest="filter_cutoff", help="Hz, < 7.5")
    t.add_argument(
        "--action-scale",
        type=_finite_float,
        dest="action_scale",
        help="rad of joint-target offset per unit of action (default: the task's)",
    )
    t.add_argument("--mu-init", type=_finite_float, dest="mu_init", help="starting mu in [0, 1]")
    t.add_argument(
        "--curriculum-threshold",
        type=_finite_float,
        dest="curriculum_threshold",
        metavar="R_BAR",
        help="window mean of what the rule judges (the task's metric, or --curriculum-metric) "
        "that advances mu (default: the task's R_bar; `mjx-skills tasks` lists both)",
    )
    t.add_argument(
        "--curriculum-metric",
        dest="curriculum_metric",
        metavar="NAME",
        help="what the threshold rule judges: return, success or one of the task's "
        "episode stats, e.g. landed_flip (default: the task's; another needs "
        "--curriculum-threshold)",
    )
    t.add_argument(
        "--curriculum-step",
        type=_finite_float,
        dest="curriculum_step",
        help="how much mu grows per advance, in (0, 1] (default: the task's)",
    )
    t.add_argument(
        "--curriculum-window",
        type=_finite_float,
        dest="curriculum_window",
        metavar="W",
        help="episodes pooled per decision, per env (0: each iteration's; default: the task's)",
    )
    t.add_argument(
        "--curriculum-restart",
        action=argparse.BooleanOptionalAction,
        dest="curriculum_restart",
        help="a move of mu restarts the episodes in progress at the new mu, so the next "
        "decision comes an episode sooner (default: off)",
    )
    t.add_argument(
        "--curriculum-retreat",
        type=_finite_float,
        dest="curriculum_retreat",
        metavar="R",
        help="a window's mean return below R steps mu back down (default: never)",
    )
    t.add_argument(
        "--curriculum-retreat-patience",
        type=_positive_int,
        dest="curriculum_retreat_patience",
        metavar="K",
        help="with --curriculum-retreat: step down only after K such windows in a row",
    )
    t.add_argument(
        "--curriculum-retreat-depth",
        type=_positive_int,
        dest="curriculum_retreat_depth",
        metavar="D",
        help="with --curriculum-retreat: never more than D steps under the highest mu reached",
    )
    t.add_argument("--devices", type=_positive_int, help="use the first N local devices")
    t.add_argument(
        "--task-option",
        type=parse_task_option,
        action="append",
        dest="task_options",
        metavar="NAME=VALUE",
        help="a task option, e.g. obstacle_height=0.5 (see `mjx-skills tasks`)",
    )
    t.add_argument(
        "--max-minutes",
        type=_finite_float,
        dest="max_minutes",
        help="stop after this many minutes, with a checkpoint",
    )
    t.add_argument(
        "--until-success",
        type=_finite_float,
        dest="until_success",
        metavar="RATE",
        help="stop, with a checkpoint, once an evaluation at mu = 1 succeeds this often",
    )
    t.add_argument(
        "--recipe",
        metavar="NAME|FILE",
        help="train in stages whose settings change as mu climbs (curricula/recipes/)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress display")

    e = sub.add_parser("eval", help="evaluate a run's policy over many episodes")
    e.add_argument("run_dir", type=pathlib.Path)
    e.add_argument("--mu", type=_finite_float, default=1.0)
    e.add_argument("--episodes", type=_count(2**16), default=1000)
    e.add_argument("--seed", type=_seed, default=0)
    e.add_argument("--best", action="store_true", help="the best checkpoint, not the newest")
    e.add_argument(
        "--stochastic", action="store_true", help="sample actions, as training does (not the mode)"
    )

    k = sub.add_parser("tasks", help="list the tasks")
    k.add_argument("--json", action="store_true", help="machine-readable list")

    w = sub.add_parser("sweep", help="train a grid of observation x network x seed")
    w.add_argument("task")
    w.add_argument("--obs", type=_choices_list(("full", "reduced")), default=["full", "reduced"])
    w.add_argument("--net", type=_names_list, default=["small", "large"])
    w.add_argument("--seeds", type=_count(1000), default=1)
    w.add_argument(
        "--first-seed",
        type=_nonneg_int,
        default=0,
        dest="first_seed",
        help="seeds first-seed .. first-seed + seeds - 1 (a study split over machines)",
    )
    w.add_argument("--steps", type=_positive_int, help="total env steps of each run")
    w.add_argument("--num-envs", type=_positive_int, dest="num_envs")
    w.add_argument("--preset", choices=PRESET_NAMES)
    w.add_argument("--sweep-dir", type=pathlib.Path, dest="sweep_dir")
    w.add_argument("--quiet", action="store_true")

    p = sub.add_parser("plot", help="curriculum curves of runs or sweeps")
    p.add_argument("dirs", nargs="+", type=pathlib.Path)
    p.add_argument("--out", type=pathlib.Path, required=True)
    p.add_argument("--x", choices=("env_steps", "wall_s"), default="env_steps")
    p.add_argument(
        "--y",
        default="curriculum",
        help="curriculum, return, success, or any metrics.jsonl key (e.g. loss/v_loss)",
    )
    p.add_argument("--log-y", action="store_true", help="logarithmic y axis")

    r = sub.add_parser("render", help="video of a trained policy")
    r.add_argument("run_dir", type=pathlib.Path)
    r.add_argument("--out", type=pathlib.Path, help="FILE.mp4 or FILE.gif")
    r.add_argument("--sheet", type=pathlib.Path, help="also a contact-sheet PNG")
    r.add_argument("--mu", type=_finite_float, default=1.0)
    r.add_argument("--episodes", type=_count(4096), default=1)
    r.add_argument("--camera", default="track")
    r.add_argument("--every", type=_count(10_000), default=4, help="render every N-th step")
    r.add_argument("--size", type=_size, default=(320, 240), help="WxH, e.g. 320x240")
    r.add_argument("--best", action="store_true", help="the best checkpoint, not the newest")
    r.add_argument("--seed", type=_seed, default=0, help="the episodes' starts and samples")
    r.add_argument(
        "--stochastic", action="store_true", help="sample actions, as training does (not the mode)"
    )
    return parser


def parse_task_option(text: str) -> tuple[str, float]:
    """`obstacle_height=0.5` as ("obstacle_height", 0.5); benchmarks/skills.py takes it too."""
    name, eq, value = text.partition("=")
    if not eq or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), _finite_float(value)


def _names_list(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
    return names


def _choices_list(choices: tuple[str, ...]):
    def parse(text: str) -> list[str]:
        names = _names_list(text)
        bad = [n for n in names if n not in choices]
        if bad:
            raise argparse.ArgumentTypeError(f"{bad[0]!r} is not one of {', '.join(choices)}")
        return names

    return parse


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH like 320x240, got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"size must be 16..4096 per side, got {text!r}")
    return w, h


def cmd_tasks(args) -> int:
    from mjx_skills.stages import shipped_recipes
    from mjx_skills.tasks import TASKS, task_options

    recipes = shipped_recipes()
    summaries = [
        t.summary()
        | {"options": task_options(n), "recipes": [r for r, task in recipes.items() if task == n]}
        for n, t in TASKS.items()
    ]
    if args.json:
        print(json.dumps(summaries, indent=2))
    else:
        for s in summaries:
            print(f"{s['name']:<14} {s['description']}\n{'':<14} curriculum: {s['curriculum']}")
            rule = f"mu += {s['step']:g} when a window's mean {s['curriculum_metric']} passes "
            rule += f"{s['curriculum_threshold']:g}"
            if s["curriculum_metric"] != "return":
                rule += f" (the return's R_bar: {s['threshold']:g})"
            print(f"{'':<14} {rule}")
            if s["options"]:
                opts = ", ".join(f"{k}={v:g}" for k, v in s["options"].items())
                print(f"{'':<14} options (--task-option): {opts}")
            if s["recipes"]:
                print(f"{'':<14} staged recipe (--recipe): {', '.join(s['recipes'])}")
    return 0


def _num_devices(args) -> int:
    """The devices a `train` command runs on: the first --devices N local ones, else all."""
    import jax

    return args.devices or len(jax.local_devices())


def _train_config(args):
    """The config a `train` command asks for: preset (or saved run) plus overrides."""
    import jax

    from mjx_skills.config import PRESETS, override
    from mjx_skills.stages import RESUMABLE, starting_config
    from mjx_skills.tasks import get_task
    from mjx_skills.train import load_run_config

    overrides = {
        "ppo.num_envs": args.num_envs,
        "ppo.unroll_length": args.unroll_length,
        "ppo.num_minibatches": args.minibatches,
        "ppo.num_epochs": args.epochs,
        "ppo.learning_rate": args.learning_rate,
        "ppo.desired_kl": args.desired_kl,
        "ppo.entropy_cost": args.entropy_cost,
        "ppo.entropy_cost_final": args.entropy_cost_final,
        "ppo.max_action_std": args.max_action_std,
        "ppo.max_action_std_from_mu": args.max_action_std_from_mu,
        "ppo.network": args.net,
        "env.obs": args.obs,
        "env.impl": args.impl,
        "env.filter_cutoff_hz": args.filter_cutoff,
        "env.action_scale": args.action_scale,
        "total_steps": args.steps,
        "seed": args.seed,
        "eval_every": args.eval_every,
        "checkpoint_every": args.checkpoint_every,
        "mu_init": args.mu_init,
        "curriculum_threshold": args.curriculum_threshold,
        "curriculum_step": args.curriculum_step,
        "curriculum_window": args.curriculum_window,
        "curriculum_restart": args.curriculum_restart,
        "curriculum_retreat": args.curriculum_retreat,
        "curriculum_retreat_patience": args.curriculum_retreat_patience,
        "curriculum_retreat_depth": args.curriculum_retreat_depth,
        "curriculum_metric": args.curriculum_metric,
        "max_minutes": args.max_minutes,
        "until_success": args.until_success,
    }
    if args.resume is not None:
        if args.recipe:
            raise UsageError("--resume continues a staged run with its own stages; drop --recipe")
        config = load_run_config(args.resume)
        if args.task and args.task != config.task:
            raise UsageError(f"{args.resume} is a {config.task!r} run, not {args.task!r}")
        if args.task_options:
            raise UsageError("--resume continues the saved config; cannot change task options")
        changed = {k: v for k, v in overrides.items() if v is not None}
        allowed = {*RESUMABLE, "max_minutes"}
        if set(changed) - allowed:
            names = ", ".join(sorted(set(changed) - allowed))
            raise UsageError(f"--resume continues the saved config; cannot change {names}")
        return override(config, **changed)
    if not args.task:
        raise UsageError("train needs a TASK (see `mjx-skills tasks`) or --resume RUN_DIR")
    get_task(args.task)  # an unknown task -> ValueError
    recipe = _recipe(args)
    preset = args.preset or (recipe and recipe.preset)
    preset = preset or ("cpu" if jax.default_backend() == "cpu" else "gpu")
    options = dict(args.task_options or ())  # the last of a repeated name wins
    config = starting_config(
        PRESETS[preset], args.task, recipe, options, overrides, _num_devices(args)
    )
    get_task(args.task, dict(config.task_options))  # an unknown option, bad value
    return config


def _recipe(args):
    """The recipe `--recipe` names (None without one), for the task given."""
    if not args.recipe:
        return None
    from mjx_skills.stages import load_recipe

    recipe = load_recipe(args.recipe)
    if recipe.task != args.task:
        raise UsageError(f"recipe {args.recipe} is for {recipe.task}, not {args.task}")
    return recipe


def _stages(args):
    """The stages this run trains in: the recipe's, or on --resume the run's own (None:
    an unstaged run)."""
    from mjx_skills.stages import planned_stages

    if args.resume is not None:
        return planned_stages(args.resume)
    recipe = _recipe(args)
    return recipe.stages if recipe else None


def cmd_train(args) -> int:
    import jax

    from mjx_skills import logs
    from mjx_skills.env import warp_installed
    from mjx_skills.progress import Progress
    from mjx_skills.stages import check, shipped_recipes, train_in_stages
    from mjx_skills.train import train

    devices = jax.local_devices()
    if args.devices:
        if args.devices > len(devices):
            raise UsageError(f"--devices {args.devices}: only {len(devices)} local devices")
        devices = devices[: args.devices]
    try:
        config = _train_config(args)
        config.validate(len(devices))
        stages = _stages(args)
        if stages:
            check(config, stages)  # every stage's config, before any training
    except ValueError as e:  # config values out of range, unknown task or network, recipe
        raise UsageError(str(e)) from None
    if config.env.impl == "warp" and not warp_installed():
        raise UsageError("--impl warp needs MuJoCo Warp: pip install 'mjx-skills[warp]'")
    run_dir = (
        args.resume
        or args.run_dir
        or pathlib.Path("runs") / (f"{config.task}-{time.strftime('%Y%m%d-%H%M%S')}")
    )
    print(
        f"training {config.task} on {len(devices)} {devices[0].platform} device(s): "
        f"{config.ppo.num_envs} envs, impl={config.env.impl}, "
        f"{config.total_steps:,} env steps -> {run_dir}",
        flush=True,
    )
    recipes = [r for r, task in shipped_recipes().items() if task == config.task]
    if recipes and not stages and args.resume is None:
        print(f"{config.task} has a staged recipe, which trains it further: --recipe {recipes[0]}")
    with Progress(enabled=not args.quiet) as progress:
        common = dict(resume=args.resume is not None, reporter=progress.update, say=progress.say)
        if stages:
            train_in_stages(config, run_dir, stages, devices=devices, **common)
            row = (logs.read_metrics(run_dir) or [None])[-1]
        else:
            row = train(config, run_dir, devices=devices, saved=args.resume is not None, **common)
    if not row:
        print(f"{run_dir} has already reached {config.total_steps:,} steps; pass --steps to extend")
        return 0
    ev = row.get("eval/success_rate")
    print(
        f"done: {row['env_steps']:,} env steps, mu {row['mu']:.2f} "
        f"({row['curriculum_value']:.3g}), eval success {ev if ev is None else f'{ev:.0%}'}; "
        f"artifacts in {run_dir}"
    )
    return 0


def cmd_sweep(args) -> int:
    import jax

    from mjx_skills.config import PRESETS, override, with_default_impl
    from mjx_skills.progress import Progress
    from mjx_skills.sweep import cells, run_sweep
    from mjx_skills.tasks import get_task

    try:
        get_task(args.task)
        preset = args.preset or ("cpu" if jax.default_backend() == "cpu" else "gpu")
        base = override(
            PRESETS[preset],
            task=args.task,
            total_steps=args.steps,
            **{"ppo.num_envs": args.num_envs},
        )
        base = with_default_impl(base, len(jax.local_devices()))
        grid = cells(args.obs, args.net, args.seeds, args.first_seed)
        for c in grid:
            cell = {"env.obs": c.obs, "ppo.network": c.network, "seed": c.seed}
            override(base, **cell).validate(len(jax.local_devices()))
    except ValueError as e:
        raise UsageError(str(e)) from None
    sweep_dir = args.sweep_dir or pathlib.Path("runs") / (
        f"sweep-{args.task}-{time.strftime('%Y%m%d-%H%M%S')}"
    )
    print(f"sweep of {len(grid)} runs of {args.task} -> {sweep_dir}", flush=True)
    with Progress(enabled=not args.quiet) as progress:
        run_sweep(base, sweep_dir, grid, say=progress.say, reporter=progress.update)
    print(f"done: {len(grid)} runs in {sweep_dir}")
    return 0


def cmd_plot(args) -> int:
    from mjx_skills.plots import IMAGE_SUFFIXES, plot

    if args.out.suffix.lower() not in IMAGE_SUFFIXES:
        raise UsageError(f"--out must end in one of {', '.join(IMAGE_SUFFIXES)}: {args.out}")
    try:
        lines = plot(args.dirs, args.out, x=args.x, y=args.y, log_y=args.log_y)
    except (ValueError, KeyError, OSError) as e:
        raise UsageError(str(e).strip("'\"")) from None
    print(f"wrote {args.out} ({lines} line{'s' * (lines != 1)})")
    return 0


def cmd_eval(args) -> int:
    from mjx_skills.evaluate import eval_path, evaluate_run

    try:
        r = evaluate_run(
            args.run_dir,
            mu=args.mu,
            episodes=args.episodes,
            seed=args.seed,
            best=args.best,
            stochastic=args.stochastic,
        )
    except ValueError as e:
        raise UsageError(str(e)) from None
    print(
        f"{r['task']} at mu {r['mu']:g} ({r['curriculum_value']:.3g} {r['curriculum_unit']}), "
        f"{'best ' * args.best}checkpoint {r['checkpoint']}: success {r['success_rate']:.1%} "
        f"over {r['episodes']} episodes ({r['policy']} policy), return {r['return']:.3g}, "
        f"length {r['episode_length']:.0f}; "
        f"wrote {eval_path(args.run_dir, args.best, args.stochastic)}"
    )
    return 0


def cmd_render(args) -> int:
    from mjx_skills.render import render_run

    if args.out is None and args.sheet is None:
        raise UsageError("render needs --out FILE.mp4|.gif and/or --sheet FILE.png")
    try:
        result = render_run(
            args.run_dir,
            args.out,
            mu=args.mu,
            episodes=args.episodes,
            camera=args.camera,
            every=args.every,
            size=args.size,
            sheet=args.sheet,
            best=args.best,
            seed=args.seed,
            stochastic=args.stochastic,
        )
    except ValueError as e:
        raise UsageError(str(e)) from None
    wrote = " and ".join(str(p) for p in (args.out, args.sheet) if p is not None)
    print(
        f"wrote {wrote}: {'best ' * args.best}checkpoint {result['checkpoint']}"
        f"{' (sampled actions)' * args.stochastic}, "
        f"{result['frames']} frames at {result['fps']:g} fps, "
        f"success {sum(result['success'])}/{len(result['success'])}"
    )
    return 0


def import_mujoco() -> None:
    """mujoco picks its GL backend when first imported, and a MUJOCO_GL it cannot use (a
    typo, a backend whose library is missing) fails there, under every command: one line."""
    try:
        import mujoco  # noqa: F401
    except (ImportError, OSError, RuntimeError) as e:
        gl = os.environ.get("MUJOCO_GL")
        hint = f" (MUJOCO_GL is {gl!r}: set it to egl or osmesa, or unset it)" if gl else ""
        raise UsageError(f"cannot import mujoco: {e}{hint}") from None


def use_compile_cache() -> str | None:
    """Keep XLA's compiled programs between commands (JAX's persistent cache, in
    $XDG_CACHE_HOME/mjx-skills/jax, else ~/.cache/mjx-skills/jax): a second `mjx-skills
    train` of a config compiles its iteration in seconds where the first took most of a
    minute on 2 CPU cores (benchmarks/results/compile_cache_cpu.json), and a resume or a
    stage of a recipe run again reuses it. JAX_COMPILATION_CACHE_DIR, when set, decides
    instead (empty: no cache); a default dir that cannot be written is skipped, since the
    cache only saves time. Set before JAX is imported. Returns the dir in use, if any."""
    if "JAX_COMPILATION_CACHE_DIR" in os.environ:
        return os.environ["JAX_COMPILATION_CACHE_DIR"] or None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = os.path.join(base, "mjx-skills", "jax")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    if not os.access(path, os.W_OK):
        return None
    os.environ["JAX_COMPILATION_CACHE_DIR"] = path
    return path


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        use_compile_cache()
        if args.command == "render":  # mujoco picks its GL backend when first imported
            os.environ.setdefault("MUJOCO_GL", "egl")
        import_mujoco()
        from mjx_skills import checkpoint

        commands = {
            "train": cmd_train,
            "tasks": cmd_tasks,
            "sweep": cmd_sweep,
            "plot": cmd_plot,
            "render": cmd_render,
            "eval": cmd_eval,
        }
        checkpoint.install_quiet_hook()  # tensorstore noise after reading a damaged file
        return commands[args.command](args)
    except SystemExit as e:  # --help
        return int(e.code or 0)
    except Exception as e:  # noqa: BLE001
        if not isinstance(e, UsageError):  # these import mujoco, which a UsageError may name
            from mjx_skills.checkpoint import CheckpointError
            from mjx_skills.train import RunDirError

            if not isinstance(e, (CheckpointError, RunDirError)):
                raise
        print(f"mjx-skills: error: {e}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
