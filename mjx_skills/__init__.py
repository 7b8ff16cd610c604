"""mjx-skills: curriculum learning of agile quadruped skills on MuJoCo MJX."""

import contextlib as _contextlib
import io as _io
import os as _os

__version__ = "0.1.0"

# Headless rendering: EGL works on GPU machines and with Mesa on CPUs.
_os.environ.setdefault("MUJOCO_GL", "egl")

# mujoco.mjx prints "Failed to import warp" to stdout when the optional `warp` extra is
# not installed; that is expected on the CPU path, so keep it out of our output.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401
