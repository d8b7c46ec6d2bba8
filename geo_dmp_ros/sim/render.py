"""Offscreen pictures of the cell (MuJoCo's renderer; MUJOCO_GL=egl or osmesa).

Where no OpenGL context can be created, :func:`render` raises :class:`RenderUnavailable`
naming what to install; nothing else in the package needs GL.
"""
from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from .cell import Cell

#: Debian packages that provide the offscreen GL back ends MuJoCo can use.
GL_PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}


class RenderUnavailable(RuntimeError):
    """No offscreen OpenGL context: the message says what to install."""


def render(cell: Cell, camera: str = "cell", width: int = 960, height: int = 720) -> NDArray[np.uint8]:
    """An RGB picture (height, width, 3) of the cell's current state from ``camera``
    ('cell': the whole arm; 'closeup': tool and part)."""
    if camera not in ("cell", "closeup"):
        raise ValueError(f"unknown camera {camera!r}; cameras: cell, closeup")
    if not (16 <= width <= 1280 and 16 <= height <= 960):
        raise ValueError(f"image size {width}x{height} outside 16x16 .. 1280x960")
    backend = os.environ.get("MUJOCO_GL", "")
    try:
        renderer = mujoco.Renderer(cell.model, height=height, width=width)
    except Exception as exc:  # the GL loaders raise several types; all mean "no context"
        hint = GL_PACKAGES.get(backend, GL_PACKAGES["egl"])
        raise RenderUnavailable(
            f"offscreen rendering unavailable (MUJOCO_GL={backend or 'unset'}: {exc}); "
            f"install the Debian packages '{hint}' and set MUJOCO_GL=egl "
            f"(or '{GL_PACKAGES['osmesa']}' with MUJOCO_GL=osmesa)") from exc
    try:
        mujoco.mj_forward(cell.model, cell.data)
        renderer.update_scene(cell.data, camera=camera)
        return renderer.render().copy()
    finally:
        renderer.close()


def save_png(image: NDArray[np.uint8], path: str | Path) -> Path:
    """Write an RGB image to ``path`` as PNG; returns the path."""
    from PIL import Image

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(out, format="PNG")
    return out
