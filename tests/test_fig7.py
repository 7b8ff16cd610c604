"""benchmarks/fig7.py: its table of the running jump's first stage (the env steps each run
took to raise the obstacle's top to the floor: the paper's third Fig. 7 finding), and a
study built from parts run apart (kept small with --archive, joined with --report)."""

from __future__ import annotations

import gzip
import json

import pytest
from bench_scripts import benchmark_script

from mjx_skills.config import PRESETS, override
from mjx_skills.curricula.running_jump import obstacle_height as height

fig7 = benchmark_script("fig7")


def fake_run(path, mus, obstacle_height=0.40, obs="full", seed=0):
    """A run dir with a running jump config and one metrics row per mu, 1000 steps apart,
    each with the obstacle's height there as its curriculum value (as training logs it)."""
    path.mkdir(parents=True)
    options = (("obstacle_height", obstacle_height),)
    config = override(
        PRESETS["tiny"], task="running_jump", task_options=options, seed=seed, **{"env.obs": obs}
    )
    (path / "config.json").write_text(json.dumps(config.to_dict()))
    rows = [
        {
            "iteration": i,
            "env_steps": 1000 * i,
            "mu": m,
            "curriculum_value": height(m, obstacle_height),
            # of the training episodes at that mu (none ended in the first): any stand-in
            "success_rate": m if i else None,
            "loss/v_loss": 0.5,
            "reward/forward_velocity": 1 / 3,
        }
        for i, m in enumerate(mus)
    ]
    rows[-1]["eval/success_rate"] = 0.25  # the evaluation at the end
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_first_stage_ends_where_the_obstacle_reaches_the_floor(tmp_path):
    # 0.40 m: the top reaches the floor at mu 0.05 / 0.45 = 0.111; at 0.20 m, at 0.2
    a = fake_run(tmp_path / "sw" / "fo-sn-seed0", [0.0, 0.02, 0.1, 0.12, 0.2])
    b = fake_run(tmp_path / "sw" / "fo-sn-seed1", [0.0, 0.04, 0.08])  # never got there
    c = fake_run(tmp_path / "sw" / "ro-sn-seed0", [0.0, 0.12, 0.2], obstacle_height=0.2)
    table = {
        "fo-sn": {"runs": {"sw/fo-sn-seed0": {}, "sw/fo-sn-seed1": {}}},
        "ro-sn": {"runs": {"sw/ro-sn-seed0": {}}},
    }
    fig7.add_first_stage(table, [a, b, c], "running_jump")
    fo, ro = table["fo-sn"], table["ro-sn"]
    assert fo["runs"]["sw/fo-sn-seed0"]["steps_to_obstacle"] == 3000
    assert fo["runs"]["sw/fo-sn-seed1"]["steps_to_obstacle"] is None
    assert (fo["mean_steps_to_obstacle"], fo["reached_obstacle"]) == (3000, "1/2")
    assert ro["runs"]["sw/ro-sn-seed0"]["steps_to_obstacle"] == 2000
    assert (ro["mean_steps_to_obstacle"], ro["reached_obstacle"]) == (2000, "1/1")


def test_other_tasks_get_no_first_stage_column(tmp_path):
    table = {"fo-sn": {"runs": {}}}
    fig7.add_first_stage(table, [], "backflip")
    assert table == {"fo-sn": {"runs": {}}}


def fake_part(path, obs, total_steps=3000, minutes=1.5):
    """A sweep dir as `fig7.py --obs OBS` leaves it: two seeds, the index, part.json."""
    tag = {"full": "fo", "reduced": "ro"}[obs]
    names = [f"{tag}-sn-seed{s}" for s in (0, 1)]
    fake_run(path / names[0], [0.0, 0.2, 0.5, 1.0], obs=obs)
    fake_run(path / names[1], [0.0, 0.1, 0.3], obs=obs, seed=1)
    runs = [{"run_dir": n, "finished": True} for n in names]
    index = {"task": "running_jump", "total_steps": total_steps, "runs": runs}
    (path / "sweep.json").write_text(json.dumps(index))
    part = {"obs": obs, "device": "cpu", "impl": "jax", "num_envs": 8, "minutes": minutes}
    (path / "part.json").write_text(json.dumps(part))
    return path


def test_a_study_from_two_parts_one_kept_small(tmp_path):
    full = fake_part(tmp_path / "fo", "full")
    reduced = fake_part(tmp_path / "ro", "reduced", minutes=2.25)
    kept = tmp_path / "results" / "fo"
    fig7.archive(full, kept)
    assert not (kept / "fo-sn-seed0" / "metrics.jsonl").exists()
    rows = gzip.decompress((kept / "fo-sn-seed0" / "metrics.jsonl.gz").read_bytes())
    row = json.loads(rows.decode().splitlines()[1])  # loss/ dropped, 5 significant digits
    assert row == {
        "iteration": 1,
        "env_steps": 1000,
        "mu": 0.2,
        "curriculum_value": pytest.approx(height(0.2, 0.40), abs=1e-5),
        "success_rate": 0.2,
        "reward/forward_velocity": 0.33333,
    }
    assert json.loads(rows.decode().splitlines()[-1])["eval/success_rate"] == 0.25

    out = fig7.report([kept, reduced], tmp_path / "out")
    result = json.loads(out.read_text())
    assert (tmp_path / "out" / "fig7_running_jump.png").stat().st_size > 0
    assert sorted(result["variants"]) == ["fo-sn", "ro-sn"]
    assert result["minutes_total"] == 3.75 and result["seeds"] == [0, 1]
    assert (result["device"], result["steps_per_run"]) == ("cpu", 3000)
    fo = result["variants"]["fo-sn"]  # read back from the kept, gzipped metrics
    assert fo["runs"]["fo/fo-sn-seed0"]["steps_to"] == {"0.25": 2000, "0.5": 2000, "1": 3000}
    assert fo["reached"]["1"] == "1/2" and fo["runs"]["fo/fo-sn-seed1"]["capped"]
    assert not fo["runs"]["fo/fo-sn-seed0"]["capped"]


def test_parts_with_different_budgets_are_not_one_study(tmp_path, capsys):
    a = fake_part(tmp_path / "fo", "full", total_steps=4000)
    b = fake_part(tmp_path / "ro", "reduced", total_steps=8000)
    with pytest.raises(SystemExit) as stop:
        fig7.report([a, b], tmp_path / "out")
    assert stop.value.code == 2
    assert capsys.readouterr().err == (
        "fig7.py: the parts differ in task ['running_jump'] or budget [4000, 8000]\n"
    )
    assert not (tmp_path / "out").exists()


def test_wall_minutes_count_parts_side_by_side_once():
    """Parts that trained at the same time on one card overlap: the study's wall time is
    the union of their spans, not the sum of their minutes."""
    side_by_side = [
        {"started": 0.0, "ended": 600.0},
        {"started": 60.0, "ended": 660.0},
        {"started": 1200.0, "ended": 1260.0},  # a later part, after a gap
    ]
    assert fig7.wall_minutes(side_by_side) == 12.0
    assert fig7.wall_minutes([{"minutes": 3.0}]) is None  # a part from before the spans


def test_steps_to_fractions_of_the_target_height(tmp_path):
    """25 % of a 0.40 m hurdle is 0.10 m, which the obstacle (from -0.05 m) reaches at
    mu 1/3, not at mu 0.25 as steps_to's fractions of mu count."""
    a = fake_run(tmp_path / "sw" / "fo-sn-seed0", [0.0, 0.25, 0.34, 0.7, 1.0])
    b = fake_run(tmp_path / "sw" / "fo-sn-seed1", [0.0, 0.3, 0.5], seed=1)
    c = fake_run(tmp_path / "sw" / "ro-sn-seed0", [0.0, 0.5], obstacle_height=0.2)
    table = {
        "fo-sn": {"runs": {"sw/fo-sn-seed0": {}, "sw/fo-sn-seed1": {}}},
        "ro-sn": {"runs": {"sw/ro-sn-seed0": {}}},
    }
    fig7.add_target_fractions(table, [a, b, c])
    fo, ro = table["fo-sn"], table["ro-sn"]
    assert fo["runs"]["sw/fo-sn-seed0"]["target"] == {"value": 0.4, "unit": "m"}
    # 0.10 m at mu 0.34 (row 2), 0.20 m at mu 0.556 (row 3: 0.7), 0.40 m at mu 1 (row 4)
    assert fo["runs"]["sw/fo-sn-seed0"]["steps_to_target"] == {"0.25": 2000, "0.5": 3000, "1": 4000}
    # mu 0.5 is 0.175 m: past 25 % of 0.40 m, short of 50 %
    assert fo["runs"]["sw/fo-sn-seed1"]["steps_to_target"] == {"0.25": 2000, "0.5": None, "1": None}
    assert fo["mean_steps_to_target"] == {"0.25": 2000, "0.5": 3000, "1": 4000}
    assert fo["reached_target"] == {"0.25": "2/2", "0.5": "1/2", "1": "1/2"}
    assert fo["runs"]["sw/fo-sn-seed1"]["final_value"] == pytest.approx(0.175)
    fig7.add_mean_success(table, [a, b, c])  # the success rates of the fake rows
    assert fo["runs"]["sw/fo-sn-seed0"]["mean_success_rate"] == pytest.approx(2.29 / 4)
    assert fo["mean_success_rate"] == pytest.approx((2.29 / 4 + 0.8 / 2) / 2, abs=1e-4)
    assert fo["mean_final_value"] == pytest.approx((0.40 + 0.175) / 2, abs=1e-4)
    # a 0.20 m hurdle: mu 0.5 makes 0.075 m, 25 % of 0.20 m is 0.05 m
    assert ro["runs"]["sw/ro-sn-seed0"]["target"]["value"] == 0.2
    assert ro["runs"]["sw/ro-sn-seed0"]["steps_to_target"] == {"0.25": 1000, "0.5": None, "1": None}


def test_a_study_cut_at_a_common_budget(tmp_path, capsys):
    """Parts trained with budgets of 3000 and 8000 steps are one study over their first
    3000: the longer part's rows past it are left out, as if it had stopped there."""
    short = fake_part(tmp_path / "fo", "full", total_steps=3000)
    long = fake_part(tmp_path / "ro", "reduced", total_steps=8000)
    rows = fig7.read_metrics(short / "fo-sn-seed0")  # 0, 1000, 2000, 3000 steps
    assert [r["env_steps"] for r in fig7.up_to(rows, 1500)] == [0, 1000, 2000]
    assert fig7.up_to(rows, 10**6) == rows and fig7.up_to(rows, None) == rows
    out = fig7.report([short, long], tmp_path / "out", budget=3000)
    result = json.loads(out.read_text())
    assert result["steps_per_run"] == 3000
    assert [part["trained_steps"] for part in result["parts"]] == [3000, 8000]
    fo = result["variants"]["fo-sn"]["runs"]
    assert fo["fo/fo-sn-seed0"]["env_steps"] == 3000 and not fo["fo/fo-sn-seed0"]["capped"]
    assert fo["fo/fo-sn-seed1"]["capped"]  # it stopped at 2000 steps
    assert result["variants"]["ro-sn"]["runs"]["ro/ro-sn-seed1"]["capped"]
    assert (tmp_path / "fo" / "fo-sn-seed0" / "metrics.jsonl").exists()  # the parts untouched

    with pytest.raises(SystemExit) as stop:
        fig7.report([short, long], tmp_path / "out2", budget=5000)
    assert stop.value.code == 2
    assert (
        capsys.readouterr().err
        == "fig7.py: --budget 5000 is over a part's budget (3000 env steps)\n"
    )
    twin = fake_part(tmp_path / "again" / "fo", "full")
    with pytest.raises(SystemExit):
        fig7.report([short, twin], tmp_path / "out3")
    assert "two parts share a folder name" in capsys.readouterr().err


def one_run_part(path, seed, mus, **config_fields):
    """A sweep dir of one run (`fig7.py --seeds 1 --first-seed SEED`), its config with
    `config_fields` set (None: the field left out, as a run saved before it existed)."""
    run = fake_run(path / f"fo-sn-seed{seed}", mus, seed=seed)
    config = json.loads((run / "config.json").read_text())
    for name, value in config_fields.items():
        group, _, field = name.rpartition(".")
        owner = config[group] if group else config
        owner.pop(field) if value is None else owner.update({field: value})
    (run / "config.json").write_text(json.dumps(config))
    index = {"task": "running_jump", "total_steps": config["total_steps"], "runs": []}
    index["runs"] = [{"run_dir": run.name, "finished": True}]
    (path / "sweep.json").write_text(json.dumps(index))
    (path / "part.json").write_text(json.dumps({"obs": "full", "minutes": 1.0}))
    return path


def test_seeds_run_apart_with_other_caps_are_one_variant(tmp_path):
    """Seed 0 trained for 3000 steps under a 7.5-minute cap, seed 1 for 8000 under 9
    minutes by an older commit (its config has no gae_unroll): cut at 3000 steps, which
    both reached, they differ only by seed, so they are one variant of two seeds."""
    a = one_run_part(
        tmp_path / "fo_sn_0", 0, [0.0, 0.2, 0.5, 1.0], total_steps=3000, max_minutes=7.5
    )
    b = one_run_part(
        tmp_path / "fo_sn_1",
        1,
        [0.0, 0.1, 0.2, 0.4, 0.6],
        total_steps=8000,
        max_minutes=9.0,
        **{"ppo.gae_unroll": None},
    )
    result = json.loads(fig7.report([a, b], tmp_path / "out", budget=3000).read_text())
    assert list(result["variants"]) == ["fo-sn"]
    runs = result["variants"]["fo-sn"]["runs"]
    assert sorted(runs) == ["fo_sn_0/fo-sn-seed0", "fo_sn_1/fo-sn-seed1"]
    assert runs["fo_sn_1/fo-sn-seed1"]["final_mu"] == 0.4  # the row at 3000 steps

    # a run the cap stopped short of the budget keeps its cap, so it is told apart from
    # one that got there (whose cut copy has none)
    c = one_run_part(tmp_path / "fo_sn_2", 2, [0.0, 0.1], total_steps=8000, max_minutes=9.0)
    result = json.loads(fig7.report([a, c], tmp_path / "out2", budget=3000).read_text())
    assert sorted(result["variants"]) == ["fo-sn max_minutes=0.0", "fo-sn max_minutes=9.0"]
