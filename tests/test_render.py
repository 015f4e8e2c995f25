"""The RGB-D renderer against the pinhole model: markers land on their projected keypoints,
depth is z in the optical frame, a wrist camera is placed by TCP and hand-eye, the physics is
left alone."""

from __future__ import annotations

import numpy as np
import pytest

from contactlearn.camera import PinholeCamera, camera_looking_at
from contactlearn.errors import CameraFormatError
from contactlearn.geometry import invert_pose, pose_from_rotation_translation, transform_points

pytest.importorskip("mujoco")

from contactlearn.sim import CableSceneParams, RakeSceneParams, make_env  # noqa: E402
from contactlearn.sim.appearance import MARKER_COLOURS, Appearance  # noqa: E402
from contactlearn.sim.render import RGBDRenderer  # noqa: E402

#: A free marker-coloured ball the tests place in the world [m], far from everything else.
BALL = np.array([0.4, 0.3, 0.3])
BALL_RADIUS = 0.012


@pytest.fixture(scope="module")
def rake():
    env = make_env("rake", RakeSceneParams.sample(4), seed=4)
    ball = (
        f'<geom type="sphere" size="{BALL_RADIUS}" pos="{BALL[0]} {BALL[1]} {BALL[2]}" material="marker0"/>'
    )
    try:
        renderer = RGBDRenderer(env, appearance=Appearance.sample(4), extra_world=ball)
        renderer.render(PinholeCamera(100.0, 100.0, 31.5, 23.5, 64, 48, np.eye(4)))
    except Exception as error:  # no OpenGL context on this machine
        pytest.skip(f"no offscreen rendering here: {error}")
    yield env, renderer
    renderer.close()


def marker_pixels(rgb: np.ndarray, index: int) -> np.ndarray:
    """(M, 2) [px] pixels whose colour is closest to marker ``index``'s hue, strongly so."""
    colour = np.asarray(MARKER_COLOURS[index])
    image = rgb.astype(float) / 255
    norm = np.linalg.norm(image, axis=-1, keepdims=True) + 1e-9
    similarity = (image / norm) @ (colour / np.linalg.norm(colour))
    v, u = np.nonzero((similarity > 0.97) & (norm[..., 0] > 0.25))
    return np.column_stack([u, v]).astype(float)


@pytest.mark.parametrize("principal", [(159.5, 119.5), (141.0, 131.0)])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.09, -0.05)])
def test_a_ball_lands_on_its_projection_with_any_principal_point(rake, principal, offset):
    env, renderer = rake
    env.reset()
    eye = BALL + [0.1, -0.5, 0.3]
    look = camera_looking_at(eye, BALL + [*offset, 0.0])
    camera = PinholeCamera(290.0, 305.0, *principal, 320, 240, look)
    frame = renderer.render(camera)
    in_camera = transform_points(invert_pose(camera.T_camera_in_base), BALL)
    pixel, depth = camera.project(in_camera)
    # A sphere's outline is not centred on its centre's projection: off-axis it is stretched
    # outward by about r^2 / (2 z^2) of its offset, here < 0.05 px.
    np.testing.assert_allclose(marker_pixels(frame.rgb, 0).mean(axis=0), pixel, atol=0.15)
    # Depth is z in the optical frame: the ball's front along the central ray is r nearer.
    ray = np.linalg.norm(in_camera) / in_camera[2]
    u, v = np.rint(pixel).astype(int)
    assert frame.depth[v, u] == pytest.approx(depth - BALL_RADIUS / ray, abs=3e-4)


def test_depth_of_the_floor_is_the_z_of_the_ray_through_each_pixel(rake):
    env, renderer = rake
    env.reset()
    eye = np.array([2.0, 2.0, 0.5])  # looking down at the floor (z = -0.8), away from the scene
    camera = PinholeCamera(200.0, 220.0, 70.0, 50.0, 160, 120, camera_looking_at(eye, eye + [0.3, 0.2, -1]))
    frame = renderer.render(camera)
    v, u = np.mgrid[0:120:7, 0:160:9]
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], -1)
    R, p = camera.T_camera_in_base[:3, :3], camera.T_camera_in_base[:3, 3]
    z = (-0.8 - p[2]) / (rays @ R.T)[..., 2]  # where each ray meets the floor
    np.testing.assert_allclose(frame.depth[v, u], z, rtol=2e-4)
    assert frame.rgb.shape == (120, 160, 3) and frame.depth.dtype == np.float32


def test_a_wrist_camera_is_placed_by_the_tcp_and_the_hand_eye_transform(rake):
    env, renderer = rake
    env.reset()
    T_camera_in_tcp = pose_from_rotation_translation(np.eye(3), [0.03, -0.06, 0.02])
    T_tcp = env.T_tcp_home @ pose_from_rotation_translation(np.eye(3), [0.0, 0.1, -0.3])
    wrist = PinholeCamera(150.0, 150.0, 79.5, 59.5, 160, 120, T_camera_in_tcp=T_camera_in_tcp)
    by_tcp = renderer.render(wrist, T_tcp_in_base=T_tcp)
    direct = renderer.render(PinholeCamera(150.0, 150.0, 79.5, 59.5, 160, 120), T_tcp @ T_camera_in_tcp)
    np.testing.assert_array_equal(by_tcp.rgb, direct.rgb)
    np.testing.assert_allclose(by_tcp.T_camera_in_base, T_tcp @ T_camera_in_tcp)


def test_rendering_leaves_the_physics_alone_and_the_hand_can_hide_the_object(rake):
    env, renderer = rake
    obs = env.reset()
    before = env.data.qpos.copy(), env.data.time
    centre = obs.T_object_in_base[:3, 3]
    camera = PinholeCamera(
        300.0, 300.0, 159.5, 119.5, 320, 240, camera_looking_at(centre + [0, -0.5, 0.4], centre)
    )
    seen = len(marker_pixels(renderer.render(camera).rgb, 0))
    head = transform_points(obs.T_object_in_base, env.keypoints_in_object[0])
    toward_camera = camera.T_camera_in_base[:3, 3] - head
    palm = pose_from_rotation_translation(np.eye(3), head + 0.25 * toward_camera)
    renderer.set_hand(palm)
    hidden = len(marker_pixels(renderer.render(camera).rgb, 0))
    renderer.set_hand(None)
    assert seen > 20 and hidden == 0
    np.testing.assert_array_equal(env.data.qpos, before[0])
    assert env.data.time == before[1]


def test_bad_cameras_are_one_line_errors(rake):
    env, renderer = rake
    with pytest.raises(CameraFormatError, match="needs 'width' and 'height'"):
        renderer.render(PinholeCamera(100.0, 100.0, 50.0, 50.0), np.eye(4))
    with pytest.raises(CameraFormatError, match="expected exactly one of"):
        renderer.render(PinholeCamera(100.0, 100.0, 50.0, 50.0, 64, 48, np.eye(4)), np.eye(4))
    with pytest.raises(CameraFormatError, match="no 'T_camera_in_tcp'"):
        renderer.render(PinholeCamera(100.0, 100.0, 50.0, 50.0, 64, 48), T_tcp_in_base=np.eye(4))
    with pytest.raises(CameraFormatError, match="draws <= 640 x 480"):
        renderer.render(PinholeCamera(100.0, 100.0, 50.0, 50.0, 1280, 960, np.eye(4)))


def test_the_cable_plug_is_its_marker():
    env = make_env("cable", CableSceneParams.sample(2), seed=2)
    obs = env.reset()
    plug = obs.T_object_in_base[:3, 3]
    camera = PinholeCamera(300.0, 300.0, 79.5, 59.5, 160, 120, camera_looking_at(plug + [0, -0.4, 0.3], plug))
    try:
        renderer = RGBDRenderer(env)
    except Exception as error:
        pytest.skip(f"no offscreen rendering here: {error}")
    with renderer:
        centroid = marker_pixels(renderer.render(camera).rgb, 0).mean(axis=0)
    np.testing.assert_allclose(centroid, [79.5, 59.5], atol=1.0)  # the housing hides its top
