"""Analysis on real (tiny) runs: plot, sweep, render and the two notebooks.

One module fixture trains a run and a two-seed sweep with the `tiny` preset, changing only
total_steps / seed / eval_every / checkpoint_every, so the whole process shares one
compiled PPO iteration with the other test files. Rendering needs MUJOCO_GL=egl before
mujoco is imported; conftest.py imports mujoco first (through mjx_skills.env), so unless
the backend already is headless the render checks run in a subprocess with MUJOCO_GL=egl.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
HEADLESS_GL = ("egl", "osmesa")


def _gl_ready_in_process() -> bool:
    """Can this process render? Only if mujoco is not imported yet (it will pick up
    MUJOCO_GL from above) or it was imported with a headless backend."""
    mj = sys.modules.get("mujoco")
    if mj is None:
        return os.environ["MUJOCO_GL"] in HEADLESS_GL
    ctx = getattr(mj, "GLContext", None)
    return ctx is not None and ctx.__module__.rsplit(".", 1)[-1] in HEADLESS_GL


RENDER_IN_PROCESS = _gl_ready_in_process()  # decided before this module imports mujoco

import json  # noqa: E402
import math  # noqa: E402
import pathlib  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from mjx_skills import cli, plots  # noqa: E402
from mjx_skills.config import PRESETS, override  # noqa: E402
from mjx_skills.logs import CONFIG, METRICS, read_metrics  # noqa: E402
from mjx_skills.sweep import cells, run_sweep  # noqa: E402
from mjx_skills.train import train  # noqa: E402

pytestmark = [
    pytest.mark.slow,
    # launching the render subprocess and the notebook kernels forks a process that has JAX
    pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning"),
]

NOTEBOOKS = pathlib.Path(__file__).parents[1] / "notebooks"
# 4 iterations of 16 envs x 16 steps; evaluations at 2 and 4, one checkpoint at the end.
TINY = {"total_steps": 1024, "eval_every": 2, "checkpoint_every": 4}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A run (seed 2), a copy of it relabelled ro-sn with a curriculum that climbs to 1,
    and a sweep of fo-sn over seeds 0 and 1, all with the tiny preset's shapes."""
    root = tmp_path_factory.mktemp("analysis")
    base = override(PRESETS["tiny"], **TINY)
    run = root / "run-seed2"
    train(override(base, seed=2), run, say=lambda _: None)

    # Plots read only config.json and metrics.jsonl: a second label needs no training.
    rising = root / "ro-rising"
    shutil.copytree(run, rising, ignore=shutil.ignore_patterns("checkpoints", "tb"))
    config = json.loads((rising / CONFIG).read_text())
    config["env"]["obs"] = "reduced"
    (rising / CONFIG).write_text(json.dumps(config))
    rows = read_metrics(rising)
    for r in rows:  # mu 0.3, 0.6, 0.9, 1.0: reaches 0.25 / 0.5 / 1 at 256 / 512 / 1024 steps
        r["mu"] = min(1.0, 0.3 * r["iteration"])
        r["curriculum_value"] = 0.5 + 2.0 * r["mu"]
        # a return in every row: a tiny run logs none when no episode ends in its 64 steps
        r["episode_return"] = 0.5 * r["iteration"]
    (rising / METRICS).write_text("".join(json.dumps(r) + "\n" for r in rows))

    sweep_dir = root / "sweep"
    said: list[str] = []
    grid = cells(["full"], ["small"], 2)
    sweep_rows = run_sweep(base, sweep_dir, grid, say=said.append)
    return SimpleNamespace(
        root=root,
        base=base,
        grid=grid,
        run=run,
        rising=rising,
        sweep=sweep_dir,
        sweep_rows=sweep_rows,
        said=said,
    )


# ---------------------------------------------------------------- plot


def test_plot_two_labels_writes_a_png(trained, tmp_path):
    out = tmp_path / "deep" / "curves.png"
    assert plots.plot([trained.run, trained.rising], out) == 2
    with Image.open(out) as img:
        img.verify()
    with Image.open(out) as img:
        assert img.format == "PNG"
        assert img.size[0] > 0 and img.size[1] > 0


@pytest.mark.parametrize("y", plots.Y_AXES)
@pytest.mark.parametrize("x", sorted(plots.X_AXES))
def test_plot_every_axis(trained, tmp_path, x, y):
    out = tmp_path / f"{x}-{y}.png"
    assert plots.plot([trained.run, trained.rising, trained.sweep], out, x=x, y=y) == 2
    assert out.stat().st_size > 0


def test_curves_of_a_sweep_group_the_seeds(trained):
    dirs = plots.run_dirs([trained.sweep])
    assert [d.name for d in dirs] == ["fo-sn-seed0", "fo-sn-seed1"]
    data = plots.curves(dirs)
    assert list(data) == ["fo-sn"]
    grid, mean, lo, hi, n = data["fo-sn"]
    assert n == 2
    assert len(grid) == len(mean) == len(lo) == len(hi)
    assert np.all(lo <= mean + 1e-9) and np.all(mean <= hi + 1e-9)
    assert grid[-1] == pytest.approx(TINY["total_steps"])


def test_curves_follow_the_metrics(trained):
    """The rising copy's curriculum curve is its rows' curriculum value."""
    grid, mean, _, _, n = plots.curves([trained.rising])["ro-sn"]
    assert n == 1
    rows = read_metrics(trained.rising)
    for r in rows:
        i = int(np.argmin(np.abs(grid - r["env_steps"])))
        if grid[i] == pytest.approx(r["env_steps"]):
            assert mean[i] == pytest.approx(r["curriculum_value"], rel=1e-5)
    assert mean[-1] == pytest.approx(2.5)


def test_any_metric_can_be_the_y_axis(trained, tmp_path):
    """`--y loss/v_loss`: the curve is that key's values, on a log axis if asked."""
    grid, mean, _, _, _ = plots.curves([trained.rising], y="loss/v_loss")["ro-sn"]
    rows = read_metrics(trained.rising)
    assert mean[0] == pytest.approx(rows[0]["loss/v_loss"], rel=1e-5)
    assert mean[-1] == pytest.approx(rows[-1]["loss/v_loss"], rel=1e-5)
    out = tmp_path / "v_loss.png"
    assert plots.plot([trained.run, trained.rising], out, y="loss/v_loss", log_y=True) == 2
    assert out.stat().st_size > 0


def test_steps_to_table_per_label_and_run(trained):
    table = plots.steps_to_table([trained.rising, trained.sweep / "fo-sn-seed0", trained.run])
    assert sorted(table) == ["fo-sn", "ro-sn"]
    rising = table["ro-sn"]
    assert rising["mean_steps_to"] == {"0.25": 256, "0.5": 512, "1": 1024}
    assert rising["reached"] == {"0.25": "1/1", "0.5": "1/1", "1": "1/1"}
    (only,) = rising["runs"].values()
    assert only["final_mu"] == 1.0 and only["seed"] == 2
    fo = table["fo-sn"]  # the tiny runs never leave mu = 0
    assert len(fo["runs"]) == 2 and fo["reached"]["0.25"] == "0/2"
    assert fo["mean_steps_to"] == {"0.25": None, "0.5": None, "1": None}


def test_label(trained):
    assert plots.label(json.loads((trained.run / CONFIG).read_text())) == "fo-sn"
    assert plots.label({"env": {"obs": "reduced"}, "ppo": {"network": "large"}}) == "ro-ln"
    assert plots.label({"env": {"obs": "full"}, "ppo": {"network": "512,256"}}) == "fo-512,256"


def test_bad_axes_raise(trained, tmp_path):
    with pytest.raises(ValueError, match="x must be"):
        plots.curves([trained.run], x="iterations")
    with pytest.raises(ValueError, match="no metric 'loss'"):
        plots.curves([trained.run], y="loss")
    with pytest.raises(ValueError):
        plots.plot([trained.run], tmp_path / "p.png", y="loss")
    assert not (tmp_path / "p.png").exists()


def test_not_a_run_dir_raises(trained, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="neither a run dir"):
        plots.run_dirs([empty])
    with pytest.raises(FileNotFoundError):
        plots.plot([trained.run, tmp_path / "missing"], tmp_path / "p.png")


def test_cli_plot(trained, tmp_path, capsys):
    out = tmp_path / "cli.png"
    assert cli.main(["plot", str(trained.run), str(trained.rising), "--out", str(out)]) == 0
    assert out.is_file() and out.stat().st_size > 0
    assert "(2 lines)" in capsys.readouterr().out

    assert cli.main(["plot", str(tmp_path / "missing"), "--out", str(tmp_path / "no.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mjx-skills: error:"), err
    assert "missing" in err[0]
    assert not (tmp_path / "no.png").exists()


def _copy_logs(src: pathlib.Path, dst: pathlib.Path) -> pathlib.Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("checkpoints", "tb"))
    return dst


def test_curves_keep_runs_that_differ_in_more_than_seed_apart(trained, tmp_path):
    other = _copy_logs(trained.run, tmp_path / "other-lr")
    config = json.loads((other / CONFIG).read_text())
    config["ppo"]["learning_rate"] = 1e-3
    (other / CONFIG).write_text(json.dumps(config))
    assert len(plots.curves([trained.run, other])) == 2


def test_plot_a_sweep_in_progress(trained, tmp_path):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    shutil.copy(trained.sweep / plots.SWEEP_INDEX, sweep / plots.SWEEP_INDEX)
    _copy_logs(trained.sweep / "fo-sn-seed0", sweep / "fo-sn-seed0")
    index = json.loads((sweep / plots.SWEEP_INDEX).read_text())
    index["runs"][1]["finished"] = False  # as run_sweep leaves it while seed 1 has not begun
    (sweep / plots.SWEEP_INDEX).write_text(json.dumps(index))
    assert plots.plot([sweep], tmp_path / "p.png") == 1


# ---------------------------------------------------------------- sweep


def test_sweep_index_and_runs(trained):
    index = json.loads((trained.sweep / plots.SWEEP_INDEX).read_text())
    assert index["task"] == "locomotion"
    assert index["total_steps"] == TINY["total_steps"]
    assert [r["run_dir"] for r in index["runs"]] == ["fo-sn-seed0", "fo-sn-seed1"]
    assert all(r["finished"] for r in index["runs"])
    assert [(r["obs"], r["network"], r["seed"]) for r in index["runs"]] == [
        ("full", "small", 0),
        ("full", "small", 1),
    ]
    for r in index["runs"]:
        run_dir = trained.sweep / r["run_dir"]
        rows = read_metrics(run_dir)
        assert len(rows) == 4 and rows[-1]["env_steps"] == TINY["total_steps"]
        config = json.loads((run_dir / CONFIG).read_text())
        assert config["seed"] == r["seed"]
        assert config["ppo"] == json.loads(json.dumps(trained.base.to_dict()["ppo"]))
    assert [row["iteration"] for row in trained.sweep_rows] == [4, 4]
    assert trained.said == ["[1/2] fo-sn-seed0", "[2/2] fo-sn-seed1"]


def test_sweep_again_skips_finished_runs(trained):
    before = {r: (trained.sweep / r / METRICS).read_text() for r in ("fo-sn-seed0", "fo-sn-seed1")}
    said: list[str] = []
    assert run_sweep(trained.base, trained.sweep, trained.grid, say=said.append) == [{}, {}]
    assert said == ["[1/2] fo-sn-seed0: finished earlier", "[2/2] fo-sn-seed1: finished earlier"]
    index = json.loads((trained.sweep / plots.SWEEP_INDEX).read_text())
    assert all(r["finished"] for r in index["runs"])
    for r, text in before.items():
        assert (trained.sweep / r / METRICS).read_text() == text


def test_cells_from_a_first_seed():
    """A study split over jobs: each job's cells carry its own seeds, so their run dirs
    never collide when the parts are reported together."""
    grid = cells(["full", "reduced"], ["small"], 1, first_seed=1)
    assert [(c.obs, c.seed, c.run_dir()) for c in grid] == [
        ("full", 1, "fo-sn-seed1"),
        ("reduced", 1, "ro-sn-seed1"),
    ]
    assert [c.seed for c in cells(["full"], ["large"], 2, first_seed=3)] == [3, 4]
    with pytest.raises(ValueError, match="first_seed must be >= 0"):
        cells(["full"], ["small"], 1, first_seed=-1)


# ---------------------------------------------------------------- render


def _render_facts(run_dir: str, tmp: str) -> dict:
    """Everything the render tests check, as JSON-able facts (runs here or in a subprocess)."""
    from mjx_skills import render

    run_dir, tmp = pathlib.Path(run_dir), pathlib.Path(tmp)
    facts: dict = {}

    # expected frame count, independently of render_run: every 10th state of each env's
    # first episode, which is first-done index + 1 states long
    run, state, facts["checkpoint"] = render.load_run(run_dir)
    qpos, outs = render.rollout(run, state, 1.0, 2)
    done = np.asarray(outs.done)
    lengths = []
    for e in range(2):
        ends = np.flatnonzero(done[:, e])
        lengths.append(int(ends[0]) + 1 if ends.size else done.shape[0])
    facts["lengths"] = lengths
    facts["episode_qpos_lengths"] = [len(q) for q in render.episode_qpos(qpos, done)]
    facts["expected"] = sum(math.ceil(n / 10) for n in lengths)

    # sampled actions: the same starts as the mode's, other motions; the same seed repeats
    sampled, _ = render.rollout(run, state, 1.0, 2, stochastic=True)
    again, _ = render.rollout(run, state, 1.0, 2, stochastic=True)
    other, _ = render.rollout(run, state, 1.0, 2, seed=1, stochastic=True)
    facts["sampled_starts_match_mode"] = bool(np.array_equal(sampled[0], qpos[0]))
    facts["sampled_moves_apart_m"] = float(np.abs(sampled[1:] - qpos[1:]).max())
    facts["sampled_repeats"] = bool(np.array_equal(sampled, again))
    facts["other_seed_apart_m"] = float(np.abs(other - sampled).max())

    kw = {"mu": 1.0, "episodes": 2, "every": 10, "size": (64, 48)}
    gif = render.render_run(run_dir, out=tmp / "x.gif", sheet=tmp / "s.png", **kw)
    facts["gif"] = gif
    with Image.open(tmp / "x.gif") as img:
        facts["gif_frames"] = img.n_frames
        facts["gif_size"] = list(img.size)
    facts["sheet_exists"] = (tmp / "s.png").is_file()
    with Image.open(tmp / "s.png") as img:
        facts["sheet_size"] = list(img.size)

    mp4 = render.render_run(run_dir, out=tmp / "x.mp4", **kw)
    facts["mp4"] = mp4
    import imageio.v3 as iio

    video = iio.imread(tmp / "x.mp4", plugin="FFMPEG")
    facts["mp4_shape"] = list(video.shape)

    def error_of(**kwargs) -> str | None:
        try:
            render.render_run(run_dir, **kwargs)
        except Exception as e:  # noqa: BLE001
            return f"{type(e).__name__}: {e}"
        return None

    facts["avi_error"] = error_of(out=tmp / "x.avi", **kw)
    facts["mu2_error"] = error_of(out=tmp / "y.gif", **(kw | {"mu": 2.0}))
    facts["wrote_after_errors"] = sorted(p.name for p in tmp.iterdir())
    # a sheet in a folder that does not exist yet (the video's folder gets created)
    facts["new_dir_sheet_error"] = error_of(
        out=tmp / "new" / "v.gif", sheet=tmp / "new_sheet" / "s.png", **kw
    )
    return facts


@pytest.fixture(scope="module")
def render_facts(trained, tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("render")
    if RENDER_IN_PROCESS:
        return _render_facts(str(trained.run), str(tmp))
    here = pathlib.Path(__file__).parent
    code = (
        "import json, sys\n"
        f"sys.path.insert(0, {str(here)!r})\n"
        "from test_analysis import _render_facts\n"
        f"print('FACTS ' + json.dumps(_render_facts({str(trained.run)!r}, {str(tmp)!r})))\n"
    )
    env = dict(os.environ)  # MUJOCO_GL=egl (set above) and conftest's JAX cache
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=420
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("FACTS ")]
    assert line, proc.stdout[-2000:] + proc.stderr[-2000:]
    return json.loads(line[-1].removeprefix("FACTS "))


def test_render_frame_count(render_facts):
    f = render_facts
    assert f["episode_qpos_lengths"] == f["lengths"]
    assert f["gif"]["frames"] == f["expected"] > 0
    assert f["gif"]["fps"] == pytest.approx(10.0)  # every 10th 100 Hz control step
    assert len(f["gif"]["success"]) == 2
    assert all(isinstance(s, bool) for s in f["gif"]["success"])


def test_render_samples_actions_on_request(render_facts):
    f = render_facts
    assert f["sampled_starts_match_mode"]
    assert f["sampled_moves_apart_m"] > 1e-3  # noise of std ~0.7 moves the joints
    assert f["sampled_repeats"]
    assert f["other_seed_apart_m"] > 1e-3


def test_render_gif_and_sheet(render_facts):
    f = render_facts
    assert f["gif_frames"] == f["expected"]
    assert f["gif_size"] == [64, 48]
    assert f["sheet_exists"]
    assert f["gif"]["checkpoint"] == f["checkpoint"]  # the sheet's stride once overwrote it
    # up to 12 frames spread over the video, 4 per row
    shown = min(12, math.ceil(f["expected"] / max(1, f["expected"] // 12)))
    assert f["sheet_size"] == [4 * 64, math.ceil(shown / 4) * 48]


def test_render_mp4(render_facts):
    f = render_facts
    assert f["mp4"]["frames"] == f["expected"]
    assert f["mp4_shape"] == [f["expected"], 48, 64, 3]


def test_render_rejects_bad_input(render_facts):
    f = render_facts
    assert f["avi_error"] is not None and f["avi_error"].startswith("ValueError"), f["avi_error"]
    assert f["mu2_error"] is not None and f["mu2_error"].startswith("ValueError"), f["mu2_error"]
    assert "x.avi" not in f["wrote_after_errors"] and "y.gif" not in f["wrote_after_errors"]


def test_render_sheet_into_a_new_folder(render_facts):
    assert render_facts["new_dir_sheet_error"] is None, render_facts["new_dir_sheet_error"]


# ---------------------------------------------------------------- notebooks


def test_notebooks_are_clean():
    nbformat = pytest.importorskip("nbformat")
    for name in ("curriculum_curves.ipynb", "skills_gallery.ipynb"):
        nb = nbformat.read(NOTEBOOKS / name, as_version=4)
        nbformat.validate(nb)
        first = nb.cells[0]
        assert first.cell_type == "code" and "parameters" in first.metadata.get("tags", [])
        assert "RUNS =" in first.source and "MJX_SKILLS_RUNS" in first.source
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, name
    gallery = nbformat.read(NOTEBOOKS / "skills_gallery.ipynb", as_version=4)
    src = gallery.cells[0].source
    assert src.index('os.environ.setdefault("MUJOCO_GL", "egl")') < src.index("RUNS =")
    assert "import mjx_skills" not in src and "from mjx_skills" not in src


def _execute(name: str, runs: list[pathlib.Path], monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel

    try:
        KernelSpecManager().get_kernel_spec("python3")
    except NoSuchKernel:
        pytest.skip("no python3 Jupyter kernel (pip install ipykernel)")
    monkeypatch.setenv("MJX_SKILLS_RUNS", ",".join(map(str, runs)))
    monkeypatch.setenv("MUJOCO_GL", "egl")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
    )
    client.execute()  # raises CellExecutionError on the first failing cell
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    return text, images


def test_curriculum_curves_notebook(trained, monkeypatch):
    text, images = _execute(
        "curriculum_curves.ipynb", [trained.run, trained.rising, trained.sweep], monkeypatch
    )
    assert "4 runs" in text
    assert len(images) == 3  # curves, success, reward terms
    rising = [ln for ln in text.splitlines() if ln.startswith("| ") and "/ro-rising" in ln]
    assert len(rising) == 1
    assert [c.strip() for c in rising[0].strip("|").split("|")][-3:] == ["256", "512", "1,024"]
    fo = [ln for ln in text.splitlines() if ln.startswith("| mean of fo-sn")]
    assert len(fo) == 1 and fo[0].count("- (0/3)") == 3
    assert "target speed" in text


def test_skills_gallery_notebook(trained, monkeypatch):
    # the sweep only: each run dir costs a rollout compile (render.rollout bakes the
    # policy parameters into the jitted function)
    text, images = _execute("skills_gallery.ipynb", [trained.sweep], monkeypatch)
    assert "2 runs to render" in text
    assert len(images) == 2
    for name in ("sweep/fo-sn-seed0", "sweep/fo-sn-seed1"):
        assert f"{name}: locomotion fo-sn" in text
    assert text.count("; at mu 1:") == 2
    assert "0/1" in text or "1/1" in text  # the success summary


def test_group_labels_read_a_missing_field_as_its_default():
    """A config saved before a field existed groups with one that has its default; one
    that sets it otherwise is told apart by it; a field this version does not know is
    compared like any other (plot reads old and new runs alike)."""
    base = json.loads(json.dumps(override(PRESETS["tiny"], task="running_jump").to_dict()))
    old = json.loads(json.dumps(base))
    del old["ppo"]["gae_unroll"]
    other = json.loads(json.dumps(base))
    other["ppo"]["gae_unroll"] = 20
    newer = json.loads(json.dumps(base)) | {"a_later_field": 1}
    assert plots.group_labels([base, old]) == ["fo-sn", "fo-sn"]
    assert plots.group_labels([base, old, other]) == [
        "fo-sn gae_unroll=1",
        "fo-sn gae_unroll=1",
        "fo-sn gae_unroll=20",
    ]
    assert plots.group_labels([base, newer])[1] == "fo-sn a_later_field=1"
