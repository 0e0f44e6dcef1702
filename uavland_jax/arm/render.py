"""Pictures of the arm holding the UAV (MuJoCo's renderer): a still, and a rollout as an animation.

Off-screen rendering needs an OpenGL backend: on a machine without a display set MUJOCO_GL=egl
(GPU or Mesa's EGL) or MUJOCO_GL=osmesa before importing mujoco. `gl_backend()` picks one that
works when MUJOCO_GL is unset (EGL first: on Debian the packages libegl1 and libegl-mesa0 with
libgl1-mesa-dri give a software EGL context; OSMesa needs libosmesa6).

`frames` renders a sequence of qpos (the fixed-base or the moving-base model, `arm.model.build`)
with the camera following the arm's base, and on a moving base a deck plate drawn under the base
in the deck's attitude (a scene geom: the model itself has no deck geometry), so the arm, the UAV
and the deck's motion show together; `write_animation` stores them as a GIF (Pillow, which
matplotlib installs) or, where ffmpeg is on the PATH, an MP4 (matplotlib's FFMpegWriter).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from typing import Any

import numpy as np


def gl_backend() -> str:
    """Make off-screen rendering work and name its OpenGL backend: MUJOCO_GL's if set; else, where
    mujoco chose GLFW (its default) without a display, the first of "egl" and "osmesa" that creates
    a context here, installed as mujoco's context class (mujoco reads MUJOCO_GL once, at import).
    Raises RuntimeError naming the Debian packages when none works."""
    import importlib

    from mujoco.rendering.classic import gl_context

    chosen = os.environ.get("MUJOCO_GL", "").lower()
    cls = getattr(gl_context, "GLContext", None)
    module = getattr(cls, "__module__", "") or ""
    if chosen or (os.environ.get("DISPLAY") and cls is not None):
        return chosen or module.rsplit(".", 1)[-1]
    if cls is not None and not module.startswith("mujoco.glfw"):
        return module.split(".")[1] if "." in module else module
    for gl in ("egl", "osmesa"):
        try:
            ctx = importlib.import_module(f"mujoco.{gl}").GLContext
            probe = ctx(8, 8)
            probe.make_current()
            probe.free()
        except Exception:  # noqa: BLE001 (any failure of a backend: missing library, no device)
            continue
        gl_context.GLContext = ctx
        return gl
    raise RuntimeError("no OpenGL backend for off-screen rendering: expected MUJOCO_GL=egl (Debian: libegl1 "
                       "libegl-mesa0 libgl1-mesa-dri) or MUJOCO_GL=osmesa (libosmesa6), found neither working")


def _camera(lookat: Any, distance: float = 1.9, azimuth: float = -60.0, elevation: float = -15.0):
    import mujoco

    cam = mujoco.MjvCamera()
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def render(qpos: np.ndarray | None = None, width: int = 960, height: int = 720) -> np.ndarray:
    """RGB image (height, width, 3) uint8 of the system at `qpos` (default: home posture)."""
    import mujoco

    from uavland_jax.arm import model as arm_model

    gl_backend()
    m = arm_model.build()
    d = mujoco.MjData(m)
    d.qpos[:] = arm_model.home_qpos(m) if qpos is None else qpos
    mujoco.mj_forward(m, d)
    renderer = mujoco.Renderer(m, height, width)
    try:
        renderer.update_scene(d, _camera([0.3, 0.0, 0.45]))
        return renderer.render().copy()
    finally:
        renderer.close()


def save_png(path: str, qpos: np.ndarray | None = None) -> str:
    """Render and write a PNG (matplotlib); returns the path."""
    from matplotlib import image

    image.imsave(path, render(qpos))
    return path


# the deck plate: half sizes [m], its top this far below the base origin, colour
DECK_HALF = (0.9, 0.7, 0.02)
DECK_RGBA = (0.35, 0.45, 0.55, 1.0)


def frames(model: Any, qpos: np.ndarray, width: int = 480, height: int = 360, follow: bool = True,
           distance: float = 2.2, azimuth: float = -60.0, elevation: float = -15.0,
           deck_plate: bool = True) -> np.ndarray:
    """RGB frames (T, height, width, 3) uint8 of `model` (a MuJoCo C model) at each qpos (T, nq).

    Args:
      follow: the camera's look-at point follows the arm's base and the UAV (a ship's deck moves
        by metres; the arm's motion relative to it is centimetres), else it stays at the home view's.
      deck_plate: on a moving-base model, draw a plate under the arm's base in the deck body's
        attitude (a scene geom), so that the deck's roll and pitch are visible.
    """
    import mujoco

    from uavland_jax.arm import model as arm_model

    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos: expected (T, {model.nq}), found {qpos.shape}")
    gl_backend()
    i = arm_model.ids(model)
    d = mujoco.MjData(model)
    out = np.empty((len(qpos), height, width, 3), np.uint8)
    renderer = mujoco.Renderer(model, height, width)
    try:
        for k, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_forward(model, d)
            base = np.array(d.xpos[i.base_body]) if i.base_body >= 0 else np.asarray(arm_model.BASE_POS, float)
            # between the arm's base and the UAV, a little above: both in view
            look = 0.5 * (base + d.xpos[i.uav_body]) + [0.0, 0.0, 0.1] if follow else [0.3, 0.0, 0.45]
            renderer.update_scene(d, _camera(look, distance, azimuth, elevation))
            if deck_plate and i.moving_base:
                scn = renderer.scene
                if scn.ngeom < scn.maxgeom:
                    R = np.array(d.xmat[i.deck_body]).reshape(3, 3)
                    centre = base - R @ np.array([0.0, 0.0, DECK_HALF[2]])
                    mujoco.mjv_initGeom(scn.geoms[scn.ngeom], int(mujoco.mjtGeom.mjGEOM_BOX), np.array(DECK_HALF),
                                        centre, R.reshape(-1), np.array(DECK_RGBA, np.float32))
                    scn.ngeom += 1
            out[k] = renderer.render()
    finally:
        renderer.close()
    return out


def write_animation(path: str, images: Sequence[np.ndarray] | np.ndarray, fps: float = 20.0) -> str:
    """Write frames (T, H, W, 3) uint8 as a GIF (Pillow) or an MP4 (ffmpeg via matplotlib); returns the path."""
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or len(images) == 0:
        raise ValueError(f"images: expected (T >= 1, H, W, 3) uint8 frames, found shape {images.shape}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".gif":
        from PIL import Image

        pics = [Image.fromarray(f) for f in images]
        pics[0].save(path, save_all=True, append_images=pics[1:], duration=max(1, int(round(1000.0 / fps))), loop=0)
        return path
    if ext == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise RuntimeError(f"{path}: an MP4 needs ffmpeg on the PATH, found none (write a .gif instead)")
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.animation import FFMpegWriter

        h, w = images.shape[1:3]
        fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.axis("off")
        im = ax.imshow(images[0])
        writer = FFMpegWriter(fps=fps)
        with writer.saving(fig, path, dpi=100):
            for f in images:
                im.set_data(f)
                writer.grab_frame()
        plt.close(fig)
        return path
    raise ValueError(f"{path}: expected a .gif or .mp4 file name, found {ext or 'no extension'}")


__all__ = ["DECK_HALF", "DECK_RGBA", "frames", "gl_backend", "render", "save_png", "write_animation"]
