"""Offscreen pictures of a scene (needs an OpenGL context: set ``MUJOCO_GL=egl`` or ``osmesa``
before MuJoCo is first imported on a machine without a display)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .robot import SimEnv


def render(
    env: SimEnv,
    *,
    lookat: ArrayLike | None = None,
    distance: float = 0.9,
    azimuth: float = 120.0,
    elevation: float = -25.0,
    width: int = 640,
    height: int = 480,
) -> np.ndarray:
    """(height, width, 3) uint8 RGB picture of the scene's current state.

    Parameters
    ----------
    lookat : (3,) base [m] point the camera looks at (default: the held object)
    distance : [m] camera distance from ``lookat``
    azimuth, elevation : [deg] camera direction, MuJoCo's free-camera convention
    """
    mj = env.mujoco
    camera = mj.MjvCamera()
    camera.lookat[:] = env.data.xpos[env.model.body("object").id] if lookat is None else lookat
    camera.distance, camera.azimuth, camera.elevation = distance, azimuth, elevation
    options = mj.MjvOption()
    options.sitegroup[:] = 1
    with mj.Renderer(env.model, height, width) as renderer:
        renderer.update_scene(env.data, camera, options)
        return renderer.render().copy()
