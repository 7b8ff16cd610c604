"""Look at a trained policy: roll it out in MJX and draw the frames with MuJoCo's renderer.

The rollout uses the same `Env.step` as training (so what you see is what was learned);
MuJoCo's renderer draws each frame from its qpos. Headless, set MUJOCO_GL=egl (or osmesa)
before Python starts: mujoco picks its GL backend when it is imported.
"""

from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.training.agents.ppo import networks as ppo_networks

from mjx_skills import checkpoint, ppo
from mjx_skills.train import Run, load_run_config


def load_run(run_dir: pathlib.Path) -> tuple[Run, ppo.TrainState]:
    """The run's config and its newest readable checkpoint (on the default device)."""
    run_dir = pathlib.Path(run_dir)
    config = load_run_config(run_dir)
    run = Run.build(config, devices=jax.local_devices()[:1])
    restored = checkpoint.restore_latest(run_dir, run.initial_state())
    return run, restored.state


def rollout(run: Run, state: ppo.TrainState, mu: float, steps: int | None = None, seed: int = 0):
    """Deterministic policy in one env at `mu`: qpos [T+1, nq] and the step outputs."""
    env = run.env
    steps = steps or env.task.episode_length
    policy = ppo_networks.make_inference_fn(run.networks)(
        (state.normalizer, state.params.policy), deterministic=True
    )
    mu = jnp.full((1,), mu, jnp.float32)
    env_state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(seed), 1), mu)

    @jax.jit
    def go(env_state):
        def one(s, _):
            action, _ = policy(s.obs, jax.random.PRNGKey(0))
            s, out = jax.vmap(env.step)(s, action, mu)
            return s, (s.physics.qpos[0], out)

        return jax.lax.scan(one, env_state, None, length=steps)

    _, (qpos, outs) = go(env_state)
    qpos = np.concatenate([np.asarray(env_state.physics.qpos), np.asarray(qpos)])
    return qpos, jax.device_get(outs)


def frames(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    every: int = 1,
    camera: str = "track",
    size: tuple[int, int] = (320, 240),
) -> list[np.ndarray]:
    """RGB frames [H, W, 3] of every `every`-th qpos."""
    data = mujoco.MjData(model)
    width, height = size
    out = []
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for q in qpos[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            out.append(renderer.render().copy())
    return out


def contact_sheet(images: list[np.ndarray], cols: int = 4) -> np.ndarray:
    """Tile equally sized frames into one image, row-major."""
    rows = -(-len(images) // cols)
    h, w, c = images[0].shape
    sheet = np.zeros((rows * h, cols * w, c), np.uint8)
    for i, img in enumerate(images):
        r, k = divmod(i, cols)
        sheet[r * h : (r + 1) * h, k * w : (k + 1) * w] = img
    return sheet
