"""The command line: bad input gets exit code 2 and one stderr line, never a traceback,
and never leaves a half-written run dir behind. `tasks` lists the tasks.

Everything here runs `mjx_skills.cli.main` in-process and stops before anything is
compiled, except one subprocess test of the installed console script.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys

import pytest

from mjx_skills.cli import main
from mjx_skills.config import PRESETS, override

ERROR_PREFIX = "mjx-skills: error:"


@pytest.fixture(autouse=True)
def in_tmp(tmp_path, monkeypatch):
    """Run from an empty dir, so a default run dir (runs/...) would show up here."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def listing(path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def train_config(task: str, *flags: str):
    """The config `mjx-skills train TASK FLAGS...` asks for (parsed, not run)."""
    from mjx_skills.cli import _train_config, build_parser

    return _train_config(build_parser().parse_args(["train", task, *flags]))


def usage_error(capsys, argv: list[str]) -> str:
    """Run the CLI, check it failed as a usage error and return the message."""
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in out + err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(ERROR_PREFIX), err
    return lines[0]


def tiny_run_dir(path, **fields):
    """A run dir with a config.json (of the tiny preset) and nothing else."""
    path.mkdir(parents=True)
    config = override(PRESETS["tiny"], **fields)
    (path / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    return path


@pytest.mark.parametrize(
    "args, words",
    [
        (["nosuchtask"], "unknown task 'nosuchtask'"),
        (["locomotion", "--num-envs", "-4"], "--num-envs"),
        (["locomotion", "--num-envs", "0"], "--num-envs"),
        # tiny has 2 minibatches: 15 envs do not split into them
        (["locomotion", "--preset", "tiny", "--num-envs", "15"], "num_minibatches"),
        (["locomotion", "--obs", "bogus"], "--obs"),
        (["locomotion", "--net", "bogus"], "network"),
        (["locomotion", "--steps", "abc"], "--steps"),
        (["locomotion", "--learning-rate", "nan"], "--learning-rate"),
        (["locomotion", "--learning-rate", "2"], "learning_rate"),
        (["locomotion", "--seed", "-1"], "--seed"),
        (["locomotion", "--mu-init", "1.5"], "mu_init"),
        (["locomotion", "--curriculum-step", "0"], "curriculum step must be in (0, 1]"),
        (["locomotion", "--curriculum-step", "1.5"], "curriculum step must be in (0, 1]"),
        (["locomotion", "--curriculum-threshold", "inf"], "--curriculum-threshold"),
        (["locomotion", "--curriculum-window", "-1"], "curriculum window must be in [0, 100]"),
        (["locomotion", "--curriculum-window", "nan"], "--curriculum-window"),
        (
            ["running_jump", "--curriculum-retreat", "0.9"],
            "retreat must be finite and below R_bar (0.85 success)",
        ),
        (
            ["running_jump", "--curriculum-threshold", "5.5"],
            "a threshold on the success rate must be in [0, 1), got 5.5",
        ),
        (
            ["running_jump", "--curriculum-metric", "cleared"],
            "curriculum metric cleared needs a curriculum threshold in its units "
            "(the task's are for the return and success)",
        ),
        (["locomotion", "--curriculum-retreat", "nan"], "--curriculum-retreat"),
        (["running_jump", "--curriculum-retreat-patience", "3"], "needs a curriculum retreat"),
        (
            ["running_jump", "--curriculum-retreat", "0.5", "--curriculum-retreat-depth", "0"],
            "--curriculum-retreat-depth",
        ),
        (
            [
                "running_jump",
                "--curriculum-retreat",
                "0.5",
                "--curriculum-retreat-patience",
                "1001",
            ],
            "patience must be in 1..1000",
        ),
        (["backflip", "--entropy-cost-final", "-1"], "entropy_cost_final must be in [0, 1]"),
        (["backflip", "--entropy-cost-final", "nan"], "--entropy-cost-final"),
        (["backflip", "--entropy-cost", "-0.1"], "entropy_cost must be >= 0"),
        (["wall_backflip", "--max-action-std", "0"], "max_action_std must be in (0, 100]"),
        (["wall_backflip", "--max-action-std", "inf"], "--max-action-std"),
        (
            ["wall_backflip", "--max-action-std", "0.3", "--max-action-std-from-mu", "1.5"],
            "max_action_std_from_mu must be in [0, 1]",
        ),
        (["wall_backflip", "--max-action-std-from-mu", "0.04"], "needs a cap (max_action_std)"),
        (
            ["wall_backflip", "--curriculum-metric", "landed", "--curriculum-threshold", "0.3"],
            "curriculum metric must be one of return, success, airborne_rotation, landed_flip",
        ),
        (["wall_backflip", "--curriculum-metric", "landed_flip"], "needs a curriculum threshold"),
        (["locomotion", "--curriculum-metric", "landed_flip"], "for locomotion, got 'landed_flip'"),
        # a prefix of a flag is no flag (argparse's default would read it as the flag)
        (["backflip", "--entropy", "0.1"], "unrecognized arguments: --entropy"),
        (["backflip", "--learning", "1e-3"], "unrecognized arguments: --learning"),
        (["locomotion", "--filter-cutoff", "8"], "filter cutoff"),
        (["locomotion", "--action-scale", "0"], "action scale must be in (0, 3] rad"),
        (["backflip", "--action-scale", "3.5"], "action scale must be in (0, 3] rad"),
        (["backflip", "--action-scale", "far"], "--action-scale"),
        (["backflip", "--until-success", "1.5"], "until_success must be in [0, 1]"),
        (["backflip", "--until-success", "nan"], "--until-success"),
        (["locomotion", "--devices", "64"], "--devices"),
        (["locomotion", "--preset", "huge"], "--preset"),
        (["locomotion", "--no-such-flag"], "--no-such-flag"),
        ([], "TASK"),
        (["running_jump", "--task-option", "height=0.5"], "no option 'height'"),
        (["running_jump", "--task-option", "obstacle_height=2"], "obstacle_height must be in"),
        (["running_jump", "--task-option", "obstacle_height"], "NAME=VALUE"),
        (["locomotion", "--task-option", "obstacle_height=0.3"], "no option"),
        (["backflip", "--recipe", "wall_backflip"], "is for wall_backflip, not backflip"),
        (["wall_backflip", "--recipe", "no_such"], "no recipe 'no_such': give a file or one of"),
        (["wall_backflip", "--recipe", "absent.json"], "cannot read recipe absent.json"),
        (
            ["wall_backflip", "--recipe", "wall_backflip", "--learning-rate", "2"],
            "learning_rate must be in (0, 1]",
        ),
    ],
)
def test_bad_train_arguments(capsys, in_tmp, args, words):
    run_dir = in_tmp / "run"
    line = usage_error(capsys, ["train", *args, "--run-dir", str(run_dir)])
    assert words in line
    assert listing(in_tmp) == []  # no run dir, no runs/


def test_no_command(capsys, in_tmp):
    usage_error(capsys, [])
    usage_error(capsys, ["nosuchcommand"])
    assert listing(in_tmp) == []


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    assert "train" in capsys.readouterr().out


def test_resume_missing_dir(capsys, in_tmp):
    missing = in_tmp / "nonexistent"
    line = usage_error(capsys, ["train", "--resume", str(missing)])
    assert str(missing) in line
    assert not missing.exists()
    line = usage_error(capsys, ["train", "--resume", "/nonexistent"])
    assert "/nonexistent" in line
    assert not os.path.exists("/nonexistent")


def test_resume_without_checkpoints(capsys, in_tmp):
    run_dir = tiny_run_dir(in_tmp / "run")
    before = listing(run_dir)
    line = usage_error(capsys, ["train", "--resume", str(run_dir)])
    assert "no checkpoint" in line and str(run_dir) in line
    assert listing(run_dir) == before


def test_resume_unreadable_config(capsys, in_tmp):
    run_dir = in_tmp / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text("{not json")
    line = usage_error(capsys, ["train", "--resume", str(run_dir)])
    assert "config.json" in line
    assert listing(run_dir) == ["config.json"]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--obs", "reduced"], "cannot change env.obs"),
        (["--num-envs", "32"], "cannot change ppo.num_envs"),
        (["--seed", "3"], "cannot change seed"),
        (["--action-scale", "0.8"], "cannot change env.action_scale"),
        (["--curriculum-threshold", "1.0"], "cannot change curriculum_threshold"),
        (["--task-option", "obstacle_height=0.3"], "cannot change task options"),
    ],
)
def test_resume_cannot_change_structure(capsys, in_tmp, args, words):
    run_dir = tiny_run_dir(in_tmp / "run")
    before = listing(run_dir)
    line = usage_error(capsys, ["train", "--resume", str(run_dir), *args])
    assert words in line
    assert listing(run_dir) == before


def test_resume_other_task(capsys, in_tmp):
    run_dir = tiny_run_dir(in_tmp / "run")
    line = usage_error(capsys, ["train", "backflip", "--resume", str(run_dir)])
    assert "'locomotion' run" in line


def test_existing_run_dir_needs_resume(capsys, in_tmp):
    run_dir = tiny_run_dir(in_tmp / "run")
    (run_dir / "metrics.jsonl").write_text('{"iteration": 1, "env_steps": 256}\n')
    before = {p: (run_dir / p).read_bytes() for p in listing(run_dir)}
    line = usage_error(
        capsys, ["train", "locomotion", "--preset", "tiny", "--run-dir", str(run_dir)]
    )
    assert "--resume" in line
    assert {p: (run_dir / p).read_bytes() for p in listing(run_dir)} == before


def test_run_dir_is_a_file(capsys, in_tmp):
    blocker = in_tmp / "file"
    blocker.write_text("not a dir")
    for run_dir in (blocker, blocker / "run"):
        line = usage_error(
            capsys, ["train", "locomotion", "--preset", "tiny", "--run-dir", str(run_dir)]
        )
        assert f"cannot write to {run_dir}" in line
    assert listing(in_tmp) == ["file"]
    assert blocker.read_text() == "not a dir"


@pytest.mark.skipif(
    hasattr(os, "geteuid") and os.geteuid() == 0, reason="root ignores file permissions"
)
def test_run_dir_not_writable(capsys, in_tmp):
    locked = in_tmp / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        run_dir = locked / "run"
        line = usage_error(
            capsys, ["train", "locomotion", "--preset", "tiny", "--run-dir", str(run_dir)]
        )
        assert "cannot write to" in line
        assert not run_dir.exists()
    finally:
        locked.chmod(0o700)


def test_tasks_json(capsys):
    assert main(["tasks", "--json"]) == 0
    out, err = capsys.readouterr()
    tasks = json.loads(out)
    assert isinstance(tasks, list) and tasks
    for t in tasks:
        assert {"name", "curriculum", "description"} <= set(t)
        assert all(isinstance(t[k], str) and t[k] for k in ("name", "curriculum", "description"))
    assert "locomotion" in [t["name"] for t in tasks]
    by_name = {t["name"]: t for t in tasks}
    assert {"running_jump", "backflip", "barrel_roll"} <= set(by_name)
    assert by_name["running_jump"]["options"] == {
        "obstacle_height": 0.4,
        "touch_cost": 1.0,
        "contact_cost": 10.0,
        "touch_ends": 1.0,
        "rear_guide_weight": 0.0,
        "guide_weight": 20.0,
    }
    assert by_name["locomotion"]["options"] == {}
    assert (by_name["wall_backflip"]["recipes"], by_name["backflip"]["recipes"]) == (
        ["wall_backflip"],
        [],
    )
    assert by_name["backflip"]["action_scale"] == 0.8
    assert (by_name["running_jump"]["action_std_cap"], by_name["backflip"]["action_std_cap"]) == (
        [0.3, 0.12],
        None,
    )
    # the flips decide per iteration, the environment-driven tasks on num_envs episodes
    assert by_name["backflip"]["curriculum_window"] == by_name["barrel_roll"]["curriculum_window"]
    assert by_name["backflip"]["curriculum_window"] == 0.0
    assert by_name["running_jump"]["curriculum_window"] == 1.0
    assert err == ""


@pytest.mark.parametrize("flag, scale", [([], None), (["--action-scale", "0.3"], 0.3)])
def test_action_scale_flag_reaches_the_config(flag, scale):
    config = train_config("backflip", "--preset", "tiny", *flag)
    assert config.env.action_scale == scale  # None: the task's, set by Run.build


def test_entropy_flags_reach_the_config():
    """`--entropy-cost` sets the fixed cost, `--entropy-cost-final` the one at mu = 1."""
    parse = functools.partial(train_config, "backflip")
    config = parse("--entropy-cost", "1e-3")
    assert (config.ppo.entropy_cost, config.ppo.entropy_cost_final) == (1e-3, None)
    config = parse("--entropy-cost", "0.02", "--entropy-cost-final", "0.002")
    assert (config.ppo.entropy_cost, config.ppo.entropy_cost_final) == (0.02, 0.002)
    assert config.ppo.max_action_std is None  # uncapped unless asked
    assert parse("--max-action-std", "0.3").ppo.max_action_std == 0.3
    late = parse("--max-action-std", "0.3", "--max-action-std-from-mu", "0.04").ppo
    assert (late.max_action_std, late.max_action_std_from_mu) == (0.3, 0.04)


def test_curriculum_metric_reaches_the_config():
    """`--curriculum-metric` names what the threshold rule judges; the task's unless set."""
    parse = functools.partial(train_config, "wall_backflip")
    assert parse().curriculum_metric is None
    gated = parse("--curriculum-metric", "landed_flip", "--curriculum-threshold", "0.25")
    assert (gated.curriculum_metric, gated.curriculum_threshold) == ("landed_flip", 0.25)


@pytest.mark.parametrize(
    "flags, restart",
    [([], False), (["--curriculum-restart"], True), (["--no-curriculum-restart"], False)],
)
def test_curriculum_restart_flag_reaches_the_config(flags, restart):
    assert train_config("running_jump", *flags).curriculum_restart is restart


def test_flip_preset_reaches_the_config():
    """`--preset flip`: the backflip's GPU recipe (few envs, many iterations), flags on top."""
    config = train_config("backflip", "--preset", "flip", "--seed", "2")
    assert (config.ppo.num_envs, config.ppo.unroll_length, config.ppo.learning_rate) == (
        128,
        32,
        1e-3,
    )
    assert config.curriculum_step == 0.3 and config.seed == 2 and config.task == "backflip"


def test_a_recipe_reaches_the_config_under_the_flags_given(in_tmp):
    """`--recipe wall_backflip`: its preset, settings and task options, then the command
    line's over them. A folder named like it here (a run dir, say) is not the recipe."""
    (in_tmp / "wall_backflip").mkdir()
    config = train_config("wall_backflip", "--recipe", "wall_backflip")
    assert (config.ppo.num_envs, config.curriculum_threshold) == (128, 5.0)  # flip preset
    assert (config.ppo.max_action_std, config.ppo.command_normalization) == (0.3, "curriculum")
    assert dict(config.task_options)["termination_penalty"] == 10.0
    flags = ["--recipe", "wall_backflip", "--max-action-std", "0.25", "--preset", "cpu"]
    flags += ["--task-option", "termination_penalty=3"]
    mine = train_config("wall_backflip", *flags)
    assert (mine.ppo.num_envs, mine.ppo.max_action_std) == (PRESETS["cpu"].ppo.num_envs, 0.25)
    assert dict(mine.task_options)["termination_penalty"] == 3.0


def test_resume_keeps_its_own_stages(capsys, in_tmp):
    run_dir = tiny_run_dir(in_tmp / "run")
    line = usage_error(capsys, ["train", "--resume", str(run_dir), "--recipe", "wall_backflip"])
    assert "continues a staged run with its own stages" in line


def test_a_recipe_trains_in_its_stages_and_a_resume_in_the_runs_own(capsys, in_tmp, monkeypatch):
    """`train --recipe FILE` hands the recipe's config and stages to train_in_stages (which
    test_training runs for real); `--resume` of that run finds its stages in recipe.json."""
    from mjx_skills import stages

    calls = []

    def fake_train_in_stages(config, run_dir, planned, resume=False, **_):
        calls.append((config, planned, resume))
        run_dir.mkdir(exist_ok=True)
        (run_dir / "config.json").write_text(json.dumps(config.to_dict()))
        row = {"env_steps": 1, "mu": 0.5, "curriculum_value": 1.5, "iteration": 1}
        (run_dir / "metrics.jsonl").write_text(json.dumps(row) + "\n")
        (run_dir / stages.PLAN).write_text(json.dumps({"stages": [{"from_mu": 0.6}]}))
        return []

    monkeypatch.setattr(stages, "train_in_stages", fake_train_in_stages)
    recipe = {"task": "locomotion", "preset": "tiny", "settings": {"seed": 3}}
    recipe["stages"] = [{"from_mu": 0.6, "curriculum_threshold": 50.0}]
    (in_tmp / "r.json").write_text(json.dumps(recipe))
    run_dir = in_tmp / "run"
    argv = ["train", "locomotion", "--recipe", "r.json", "--run-dir", str(run_dir), "--quiet"]
    assert main(argv) == 0
    config, planned, resume = calls[-1]
    assert (config.ppo.num_envs, config.seed, resume) == (PRESETS["tiny"].ppo.num_envs, 3, False)
    assert planned == stages.parse_stages(recipe["stages"])
    assert main(["train", "--resume", str(run_dir), "--quiet"]) == 0
    assert calls[-1][1:] == (stages.parse_stages([{"from_mu": 0.6}]), True)
    assert "done: 1 env steps, mu 0.50" in capsys.readouterr().out


def test_preset_names_match_the_presets():
    from mjx_skills.cli import PRESET_NAMES

    assert set(PRESET_NAMES) == set(PRESETS)


def test_the_help_names_ppos_entropy_cost():
    from mjx_skills.cli import ENTROPY_COST
    from mjx_skills.ppo import PPOConfig

    assert ENTROPY_COST == PPOConfig().entropy_cost


def test_task_options_reach_the_saved_config(in_tmp):
    from mjx_skills.config import PRESETS, TrainConfig, override

    config = override(
        PRESETS["tiny"], task="running_jump", task_options=(("obstacle_height", 0.3),)
    )
    back = TrainConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert back == config and hash(back) == hash(config)


def test_tasks_text(capsys):
    assert main(["tasks"]) == 0
    out, _ = capsys.readouterr()
    assert "locomotion" in out
    assert "curriculum" in out


def test_console_script(tmp_path):
    exe = shutil.which("mjx-skills") or os.path.join(os.path.dirname(sys.executable), "mjx-skills")
    assert os.path.exists(exe), "the mjx-skills console script is not installed"

    done = subprocess.run(
        [exe, "tasks", "--json"], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert "locomotion" in [t["name"] for t in json.loads(done.stdout)]

    done = subprocess.run(
        [exe, "train", "nosuchtask"], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stdout + done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[-1].startswith(ERROR_PREFIX) and "nosuchtask" in lines[-1]
    assert list(tmp_path.iterdir()) == []

    # mujoco picks its GL backend at import: a MUJOCO_GL it cannot use fails every command
    bad_gl = os.environ | {"MUJOCO_GL": "bogus"}
    done = subprocess.run(
        [exe, "tasks"], capture_output=True, text=True, timeout=120, cwd=tmp_path, env=bad_gl
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith(ERROR_PREFIX) and "MUJOCO_GL is 'bogus'" in lines[0]


def test_a_renderer_that_cannot_start_is_one_error(monkeypatch):
    """MUJOCO_GL=osmesa without libOSMesa fails in PyOpenGL, and the half-built context's
    __del__ fails again when freed: one ValueError (exit 2 in the CLI), nothing printed."""
    import mujoco

    from mjx_skills import render

    class HalfBuilt:
        def __del__(self):
            raise AttributeError("'GLContext' object has no attribute '_context'")

    class NoGL:
        def __init__(self, model, height, width):
            self.context = HalfBuilt()
            raise RuntimeError("Attempt to call an undefined function OSMesaCreateContextExt")

    unraisable = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    monkeypatch.setattr(render.mujoco, "Renderer", NoGL)
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    with pytest.raises(ValueError, match=r"MUJOCO_GL=osmesa \(RuntimeError: Attempt to call"):
        render.open_renderer(model, 24, 32)
    assert unraisable == []  # the second failure was not printed
    assert sys.unraisablehook == unraisable.append  # and the hook is put back


def test_the_compile_cache_defaults_to_the_user_cache_dir(tmp_path, monkeypatch):
    from mjx_skills.cli import use_compile_cache

    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    expected = str(tmp_path / "xdg" / "mjx-skills" / "jax")
    assert use_compile_cache() == expected
    assert os.environ["JAX_COMPILATION_CACHE_DIR"] == expected and os.path.isdir(expected)


def test_the_compile_cache_keeps_an_explicit_dir_or_none(tmp_path, monkeypatch):
    from mjx_skills.cli import use_compile_cache

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "mine"))
    assert use_compile_cache() == str(tmp_path / "mine")
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", "")  # off
    assert use_compile_cache() is None and os.environ["JAX_COMPILATION_CACHE_DIR"] == ""
    assert not (tmp_path / "xdg").exists()


def test_an_unusable_default_cache_dir_is_skipped_not_an_error(tmp_path, monkeypatch):
    from mjx_skills.cli import use_compile_cache

    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR")
    (tmp_path / "xdg").write_text("a file where the cache dir would go")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert use_compile_cache() is None
    assert "JAX_COMPILATION_CACHE_DIR" not in os.environ
