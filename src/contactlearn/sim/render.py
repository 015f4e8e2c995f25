"""Offscreen pictures of a scene: :func:`render` (a free camera, for looking), and
:class:`RGBDRenderer`, colour and depth through a pinhole camera given by its intrinsics and
pose (what an RGB-D camera on the robot's wrist, or on a stand, records).

Needs an OpenGL context: without a display, ``MUJOCO_GL`` is set to ``egl`` (software rendering
on the CPU works with it) when MuJoCo is first imported through :func:`~.robot.import_mujoco`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import PinholeCamera
from ..errors import CameraFormatError
from ..geometry import check_pose
from .appearance import HAND_AWAY, Appearance
from .robot import SimEnv

#: OpenCV optical frame (x right, y down, z forward) -> MuJoCo camera frame (x right, y up,
#: looking along -z).
_OPTICAL_TO_MUJOCO = np.diag([1.0, -1.0, -1.0])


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


@dataclass(frozen=True)
class RGBDFrame:
    """One colour + depth picture, aligned (one camera), and where it was taken from.

    Attributes
    ----------
    rgb : (H, W, 3) uint8
    depth : (H, W) float32 [m], z in the optical frame; 0 where nothing is seen
    T_camera_in_base : (4, 4) optical frame in base [m]
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    T_camera_in_base: NDArray[np.float64]


class RGBDRenderer:
    """Renders a scene's current state in colour and depth through pinhole cameras.

    It keeps its own copy of the scene, decorated for the camera (:class:`~.appearance.Appearance`:
    lights, floor, sky, keypoint markers, a hand), and mirrors the environment's state into it
    at every :meth:`render`; the environment's physics is never touched.

    Parameters
    ----------
    env : the scene to draw
    appearance : lights, floor, markers and hand (default :class:`~.appearance.Appearance`)
    extra_world : more MJCF for the world body (e.g. a calibration board), seen only here
    max_width, max_height : [px] the largest picture :meth:`render` is asked for

    Examples
    --------
    >>> env = make_env("cable")                                    # doctest: +SKIP
    >>> camera = PinholeCamera(307.5, 307.5, 159.5, 119.5, 320, 240,
    ...                        T_camera_in_tcp=T_camera_in_tcp)    # doctest: +SKIP
    >>> with RGBDRenderer(env) as renderer:                        # doctest: +SKIP
    ...     frame = renderer.render(camera, T_tcp_in_base=T_wrist)  # a wrist camera
    """

    def __init__(
        self,
        env: SimEnv,
        *,
        appearance: Appearance | None = None,
        extra_world: str = "",
        max_width: int = 640,
        max_height: int = 480,
    ) -> None:
        self.env, self.mujoco = env, env.mujoco
        self.appearance = appearance or Appearance()
        decoration = self.appearance.decoration(env.params)
        decoration = replace(decoration, world=decoration.world + extra_world)
        mj = self.mujoco
        self.model = mj.MjModel.from_xml_string(env.params.to_xml(decoration))
        self.model.vis.global_.offwidth = max(int(max_width), 1)
        self.model.vis.global_.offheight = max(int(max_height), 1)
        self.data = mj.MjData(self.model)
        self._camera = self.model.camera("rgbd").id
        self._hand = int(self.model.body_mocapid[self.model.body("hand").id])
        self._target = int(self.model.body_mocapid[self.model.body("tcp_target").id])
        self._source_target = int(env.model.body_mocapid[env.model.body("tcp_target").id])
        self._hide(decoration.hidden)
        self._renderers: dict[tuple[int, int], object] = {}
        self._options = self.mujoco.MjvOption()
        self._options.sitegroup[:] = 0  # sites mark frames for people, a camera does not see them
        self.set_hand(None)

    def __enter__(self) -> RGBDRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Free the OpenGL contexts."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def set_hand(self, T_hand_in_base: ArrayLike | None) -> None:
        """Place the demonstrator's hand ((4, 4) base [m]: palm centre, fingers along x, back
        of the hand along z), or take it out of the picture (None)."""
        if T_hand_in_base is None:
            T = np.eye(4)
            T[:3, 3] = HAND_AWAY
        else:
            T = check_pose(T_hand_in_base, name="T_hand_in_base")
        self.data.mocap_pos[self._hand] = T[:3, 3]
        self.mujoco.mju_mat2Quat(self.data.mocap_quat[self._hand], T[:3, :3].ravel())

    def render(
        self,
        camera: PinholeCamera,
        T_camera_in_base: ArrayLike | None = None,
        *,
        T_tcp_in_base: ArrayLike | None = None,
    ) -> RGBDFrame:
        """Colour and depth of the environment's current state through ``camera``.

        Parameters
        ----------
        camera : intrinsics (``fx, fy, cx, cy`` [px], ``width``, ``height`` required) and,
            unless given here, its pose
        T_camera_in_base : (4, 4) optical frame (x right, y down, z forward) in base [m]
        T_tcp_in_base : (4, 4) the TCP of the robot carrying the camera, composed with the
            camera's ``T_camera_in_tcp`` (a wrist camera)

        The pose comes from exactly one of ``T_camera_in_base`` (here or the camera's) or
        ``T_tcp_in_base`` with ``camera.T_camera_in_tcp``.
        """
        T = self._camera_pose(camera, T_camera_in_base, T_tcp_in_base)
        renderer = self._renderer(camera)
        self._mirror_state()
        self._place_camera(camera, T)
        renderer.update_scene(self.data, camera=self._camera, scene_option=self._options)
        rgb = renderer.render().copy()
        renderer.enable_depth_rendering()
        try:
            renderer.update_scene(self.data, camera=self._camera, scene_option=self._options)
            depth = renderer.render().astype(np.float32)
        finally:
            renderer.disable_depth_rendering()
        far = self.model.vis.map.zfar * self.model.stat.extent
        depth[depth >= 0.999 * far] = 0.0
        return RGBDFrame(rgb, depth, T)

    # --- internals ---------------------------------------------------------------------------

    def _camera_pose(self, camera: PinholeCamera, T_camera: ArrayLike | None, T_tcp: ArrayLike | None):
        sources = [T for T in (T_camera, camera.T_camera_in_base) if T is not None]
        if T_tcp is not None:
            if camera.T_camera_in_tcp is None:
                msg = "render: T_tcp_in_base given, but the camera has no 'T_camera_in_tcp' (hand-eye)"
                raise CameraFormatError(msg)
            sources.append(check_pose(T_tcp, name="T_tcp_in_base") @ camera.T_camera_in_tcp)
        if len(sources) != 1:
            msg = (
                "render: camera pose: expected exactly one of T_camera_in_base (argument or camera) "
                f"or T_tcp_in_base with the camera's T_camera_in_tcp, got {len(sources)}"
            )
            raise CameraFormatError(msg)
        return check_pose(sources[0], name="T_camera_in_base")

    def _hide(self, names: tuple[str, ...]) -> None:
        """Make the named geoms, and all geoms of the named bodies, invisible."""
        mj, m = self.mujoco, self.model
        for name in names:
            geom = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, name)
            body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, name)
            m.geom_rgba[[geom] if geom >= 0 else m.geom_bodyid == body, 3] = 0.0

    def _renderer(self, camera: PinholeCamera):
        if camera.width is None or camera.height is None:
            msg = "render: the camera needs 'width' and 'height' [px]"
            raise CameraFormatError(msg)
        size = (camera.width, camera.height)
        limit = (self.model.vis.global_.offwidth, self.model.vis.global_.offheight)
        if size[0] > limit[0] or size[1] > limit[1]:
            msg = f"render: a {size[0]} x {size[1]} picture; this renderer draws <= {limit[0]} x {limit[1]}"
            raise CameraFormatError(msg)
        if size not in self._renderers:
            self._renderers[size] = self.mujoco.Renderer(self.model, camera.height, camera.width)
        return self._renderers[size]

    def _mirror_state(self) -> None:
        """The environment's flange pose and cable routes, into this copy of the scene.

        The flange pose is the one of the environment's last observation (``xpos``, at the start
        of the step just taken), not the integrated ``qpos``: the picture shows what the
        observation says. The flange's free joint is the scenes' only joint.
        """
        source_model, source = self.env.model, self.env.data
        flange = source_model.body("tcp").id
        self.data.qpos[:3] = source.xpos[flange]
        self.data.qpos[3:7] = source.xquat[flange]
        self.data.mocap_pos[self._target] = source.mocap_pos[self._source_target]
        self.data.mocap_quat[self._target] = source.mocap_quat[self._source_target]
        self.model.tendon_rgba[:] = source_model.tendon_rgba
        self.mujoco.mj_fwdPosition(self.model, self.data)

    def _place_camera(self, camera: PinholeCamera, T: NDArray[np.float64]) -> None:
        """Intrinsics and pose of the model camera ``rgbd``: MuJoCo's sensor model with one unit
        per pixel, the principal point as its offset from the picture's centre."""
        m, c = self.model, self._camera
        m.cam_resolution[c] = (camera.width, camera.height)
        m.cam_sensorsize[c] = (camera.width, camera.height)
        centre = ((camera.width - 1) / 2, (camera.height - 1) / 2)
        m.cam_intrinsic[c] = (camera.fx, camera.fy, centre[0] - camera.cx, centre[1] - camera.cy)
        self.data.cam_xpos[c] = T[:3, 3]
        self.data.cam_xmat[c] = (T[:3, :3] @ _OPTICAL_TO_MUJOCO).ravel()
