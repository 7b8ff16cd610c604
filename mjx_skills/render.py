"""Look at a trained policy: roll it out in MJX and draw the frames with MuJoCo's renderer.

The rollout uses the same `Env.step` as training (what you see is what was learned);
MuJoCo's renderer draws each frame from its qpos. Headless, MuJoCo needs MUJOCO_GL=egl
(GPU, or Mesa on a CPU) or osmesa, set before mujoco is imported: the CLI sets egl
unless you chose one.
"""

from __future__ import annotations

import contextlib
import gc
import os
import pathlib
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from PIL import Image, ImageDraw

from mjx_skills import ppo
from mjx_skills.brax_parts import networks as ppo_networks
from mjx_skills.evaluate import load_run
from mjx_skills.train import Run

VIDEO_SUFFIXES = (".mp4", ".gif")


def rollout(
    run: Run,
    state: ppo.TrainState,
    mu: float,
    episodes: int = 1,
    seed: int = 0,
    stochastic: bool = False,
):
    """One episode in each of `episodes` envs at `mu`: the policy's mode, or (`stochastic`)
    actions sampled as training samples them, which can behave quite differently (a
    running jump's mode that never jumps, its samples that clear; skills.json).

    Returns qpos [T+1, episodes, nq] over a whole episode length and the step outputs
    [T, episodes]; an env's episode ends at its first `done`.
    """
    mu = jnp.full((episodes,), mu, jnp.float32)
    key = jax.random.PRNGKey(seed)
    env_state = run.env.reset_batch(jax.random.split(key, episodes), mu)
    action_key = jax.random.fold_in(key, 1)  # the starts stay those of earlier renders
    qpos, outs = _episode_scan(run.env, run.networks, stochastic)(
        state.normalizer, state.params.policy, env_state, mu, action_key
    )
    qpos = np.concatenate([np.asarray(env_state.physics.qpos)[None], np.asarray(qpos)])
    return qpos, jax.device_get(outs)


_SCANS: dict = {}


def _episode_scan(env, networks, stochastic: bool):
    """Jitted rollout over one episode length; parameters are arguments, so one compile
    serves every checkpoint of runs of the same shape (`Run.build` hands out the same env
    and networks objects for those)."""
    key = (id(env), id(networks), stochastic)
    if key not in _SCANS:
        _SCANS[key] = (env, networks, _make_episode_scan(env, networks, stochastic))
    return _SCANS[key][2]  # the entry keeps env and networks alive, so their ids stay theirs


def _make_episode_scan(env, networks, stochastic: bool):
    make_policy = ppo_networks.make_inference_fn(networks)

    @jax.jit
    def go(normalizer, policy_params, env_state, mu, key):
        policy = make_policy((normalizer, policy_params), deterministic=not stochastic)

        def one(s, k):
            action, _ = policy(s.obs, k)
            s, out = env.step_batch(s, action, mu)
            return s, (s.physics.qpos, out)

        keys = jax.random.split(key, env.task.episode_length)
        _, (qpos, outs) = jax.lax.scan(one, env_state, keys)
        return qpos, outs

    return go


def episode_qpos(qpos: np.ndarray, done: np.ndarray) -> list[np.ndarray]:
    """Cut each env's trajectory at the end of its first episode (the auto-reset after
    `done` starts another one, which is not shown)."""
    out = []
    for e in range(qpos.shape[1]):
        ends = np.flatnonzero(done[:, e])
        last = ends[0] if ends.size else done.shape[0] - 1
        out.append(qpos[: last + 1, e])  # qpos[t] is the state before step t
    return out


def frames(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    every: int = 1,
    camera: str = "track",
    size: tuple[int, int] = (320, 240),
    mocap_pos: np.ndarray | None = None,
) -> list[np.ndarray]:
    """RGB frames [H, W, 3] of every `every`-th qpos, with the scene's mocap bodies
    (obstacles) at `mocap_pos` [nmocap, 3] when given."""
    if camera not in [model.camera(i).name for i in range(model.ncam)]:
        names = ", ".join(model.camera(i).name for i in range(model.ncam))
        raise ValueError(f"no camera {camera!r} in the scene; cameras: {names}")
    data = mujoco.MjData(model)
    if mocap_pos is not None:
        data.mocap_pos[:] = mocap_pos
    width, height = size
    out = []
    with open_renderer(model, height, width) as renderer:
        for q in qpos[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            out.append(renderer.render().copy())
    return out


@contextlib.contextmanager
def _unraisable_silenced():
    hook = sys.unraisablehook
    sys.unraisablehook = lambda _: None
    try:
        yield
    finally:
        sys.unraisablehook = hook


def open_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """MuJoCo's offscreen renderer. A GL backend that cannot start (MUJOCO_GL=osmesa without
    libOSMesa, EGL without a driver) fails deep in PyOpenGL, and the half-built context's
    `__del__` fails again when freed: here that is one ValueError naming the backend (the
    CLI's one-line error), and the second failure is not printed."""
    with _unraisable_silenced():
        try:
            return mujoco.Renderer(model, height=height, width=width)
        except Exception as e:  # noqa: BLE001 - whatever the backend raises
            reason = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        gc.collect()  # the failed context, freed while its __del__'s error is silenced
    backend = os.environ.get("MUJOCO_GL") or "mujoco's default"
    raise ValueError(
        f"cannot open MuJoCo's renderer with MUJOCO_GL={backend} ({reason}); headless it "
        "needs EGL (libegl1) or OSMesa (libosmesa6)"
    )


def caption(image: np.ndarray, text: str) -> np.ndarray:
    """Draw `text` in the top-left corner of a frame."""
    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img)
    draw.rectangle((0, 0, 7 * len(text) + 8, 16), fill=(0, 0, 0))
    draw.text((4, 2), text, fill=(255, 255, 255))
    return np.asarray(img)


def contact_sheet(images: list[np.ndarray], cols: int = 4) -> np.ndarray:
    """Tile equally sized frames into one image, row-major."""
    rows = -(-len(images) // cols)
    h, w, c = images[0].shape
    sheet = np.zeros((rows * h, cols * w, c), np.uint8)
    for i, img in enumerate(images):
        r, k = divmod(i, cols)
        sheet[r * h : (r + 1) * h, k * w : (k + 1) * w] = img
    return sheet


def write_video(path: pathlib.Path, images: list[np.ndarray], fps: float) -> None:
    """GIF with Pillow, MP4 with imageio's bundled ffmpeg."""
    path = pathlib.Path(path)
    if path.suffix == ".gif":
        pil = [Image.fromarray(i) for i in images]
        pil[0].save(path, save_all=True, append_images=pil[1:], duration=1000 / fps, loop=0)
    elif path.suffix == ".mp4":
        import imageio.v2 as iio  # the ffmpeg binary ships in the imageio-ffmpeg wheel

        iio.mimwrite(path, images, fps=fps, format="FFMPEG", macro_block_size=16)
    else:
        raise ValueError(f"video must end in {' or '.join(VIDEO_SUFFIXES)}, got {path.name}")


def render_run(
    run_dir: pathlib.Path,
    out: pathlib.Path | None,
    mu: float = 1.0,
    episodes: int = 1,
    camera: str = "track",
    every: int = 4,
    size: tuple[int, int] = (320, 240),
    sheet: pathlib.Path | None = None,
    best: bool = False,
    seed: int = 0,
    stochastic: bool = False,
) -> dict:
    """Render `episodes` episodes of a run's policy (newest checkpoint, or `best`) at `mu`
    to a video and/or a sheet: its mode, or (`stochastic`) sampled actions."""
    if not 0.0 <= mu <= 1.0:
        raise ValueError(f"mu must be in [0, 1], got {mu}")
    for p, ok in ((out, VIDEO_SUFFIXES), (sheet, (".png",))):
        if p is not None and pathlib.Path(p).suffix not in ok:
            raise ValueError(f"{p}: expected a {' or '.join(ok)} file")
    run, state, step = load_run(run_dir, best)
    qpos, outs = rollout(run, state, mu, episodes, seed, stochastic)
    spec = run.env.task.curriculum
    value = float(spec.value(mu))
    task = run.env.task
    mocap = None
    if task.place_mocap is not None:  # the obstacle where the episodes at this mu had it
        mocap = np.asarray(task.place_mocap(task.params(jnp.float32(mu)))[0])
    images, successes = [], []
    for e, q in enumerate(episode_qpos(qpos, np.asarray(outs.done))):
        ends = np.flatnonzero(np.asarray(outs.done)[:, e])
        successes.append(bool(np.asarray(outs.success)[ends[0], e]) if ends.size else False)
        for k, img in enumerate(frames(run.env.mj_model, q, every, camera, size, mocap)):
            t = k * every * run.env.dt
            label = f"mu {mu:.2f} | {value:.3g} {spec.unit} | ep {e} | {t:.2f} s"
            images.append(caption(img, label))
    fps = 1.0 / (every * run.env.dt)
    if out is not None:
        pathlib.Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_video(out, images, fps)
    if sheet is not None:
        pathlib.Path(sheet).parent.mkdir(parents=True, exist_ok=True)
        stride = max(1, len(images) // 12)
        Image.fromarray(contact_sheet(images[::stride][:12], cols=4)).save(sheet)
    return {"frames": len(images), "fps": fps, "success": successes, "checkpoint": step}
