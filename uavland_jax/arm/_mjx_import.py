"""`mujoco.mjx`, imported without the notice MJX prints when its optional Warp backend is absent.

MJX (3.17 and later) prints "Failed to import warp: ..." and "Failed to import mujoco_warp: ..."
to standard output on import when NVIDIA Warp is not installed. uavland_jax uses MJX's JAX
implementation only (`mjx.put_model` and `mjx.put_data` with `impl="jax"`), never the Warp one,
so the two lines say nothing about this package and would land in every CLI run's output and in
piped tables. They are dropped here; anything else the import prints is passed on.
"""

from __future__ import annotations

import contextlib
import io
import sys

_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")

_out = io.StringIO()
try:
    with contextlib.redirect_stdout(_out):
        from mujoco import mjx
finally:  # what the import printed, less the two notices, also when it raised
    sys.stdout.write("".join(line for line in _out.getvalue().splitlines(keepends=True)
                             if not line.startswith(_NOTICES)))

__all__ = ["mjx"]
