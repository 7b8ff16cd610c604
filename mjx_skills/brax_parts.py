"""The parts of brax's PPO we build on, imported in one place.

brax imports mujoco.mjx, which prints "Failed to import warp" to stdout when the optional
`warp` extra is absent (expected on the CPU path); the import is kept quiet here.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from brax.training import distribution, types
    from brax.training.acme import running_statistics
    from brax.training.agents.ppo import losses, networks

__all__ = ["distribution", "losses", "networks", "running_statistics", "types"]
