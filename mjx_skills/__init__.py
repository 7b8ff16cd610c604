"""mjx-skills: curriculum learning of agile quadruped skills on MuJoCo MJX."""

import contextlib as _contextlib
import io as _io

__version__ = "0.1.0"

# mujoco.mjx prints "Failed to import warp" to stdout when the optional `warp` extra is
# not installed; that is expected on the CPU path, so keep it out of our output.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401
