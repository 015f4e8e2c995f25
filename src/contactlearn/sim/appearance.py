"""What a camera sees of a scene beyond its physics, drawn by seed: lights, floor and sky,
coloured markers at the object's keypoints, and the demonstrator's hand and forearm.

:meth:`Appearance.decoration` gives the MJCF (a :class:`~.scenes.Decoration`) that
:class:`~.render.RGBDRenderer` adds to a scene; the physics never sees it. The markers are
spheres centred on the keypoints, one colour each, so that the keypoints are told apart; the
hand is a mocap body (palm, fingers, forearm, sleeve) the renderer places per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenes import NO_COLLISION, CableSceneParams, Decoration, RakeSceneParams, _fmt

Vec3 = tuple[float, float, float]

#: Marker colours, one per keypoint, far apart in hue (red, green, blue, yellow, magenta, cyan).
MARKER_COLOURS: tuple[Vec3, ...] = (
    (0.85, 0.1, 0.1),
    (0.1, 0.7, 0.15),
    (0.1, 0.25, 0.9),
    (0.9, 0.8, 0.1),
    (0.8, 0.1, 0.8),
    (0.1, 0.75, 0.8),
)
#: Where the hand waits when it is not in the picture (far below the floor) [m].
HAND_AWAY = (0.0, 0.0, -10.0)


@dataclass(frozen=True)
class Appearance:
    """Lights, floor, sky, markers and hand of a rendered scene.

    Attributes
    ----------
    key_light : (3,) base [m] position of the main light, pointed at ``light_target``
    key_colour : (3,) diffuse colour of the main light, 0..1
    fill_colour : (3,) diffuse colour of the fill light (opposite side)
    headlight : diffuse intensity of the camera's own light
    floor_colours : two (3,) colours of the floor's checker
    sky_colours : two (3,) colours of the sky gradient
    bench_colour : (3,) the work surface (the cable's bench, the rake's table)
    skin_colour, sleeve_colour : (3,) the hand and the forearm's sleeve
    marker_radius : [m] the keypoint markers' radius
    light_target : (3,) base [m]
    """

    key_light: Vec3 = (0.3, -1.2, 1.6)
    key_colour: Vec3 = (0.75, 0.75, 0.75)
    fill_colour: Vec3 = (0.25, 0.25, 0.25)
    headlight: float = 0.25
    floor_colours: tuple[Vec3, Vec3] = ((0.35, 0.35, 0.38), (0.25, 0.25, 0.28))
    sky_colours: tuple[Vec3, Vec3] = ((0.6, 0.65, 0.7), (0.2, 0.2, 0.25))
    bench_colour: Vec3 = (0.75, 0.65, 0.5)
    skin_colour: Vec3 = (0.85, 0.65, 0.5)
    sleeve_colour: Vec3 = (0.2, 0.3, 0.5)
    marker_radius: float = 0.012
    light_target: Vec3 = (-0.28, -0.45, 0.0)

    @classmethod
    def sample(cls, seed: int, *, marker_radius: float = 0.012) -> Appearance:
        """A varied room: the main light anywhere on a ring 1-2 m up (colour temperature and
        brightness varied), a dimmer fill light, floor, sky, bench, skin and sleeve colours."""
        rng = np.random.default_rng([seed, 7])  # its own stream: the scene's draws stay as they are
        azimuth, height, reach = rng.uniform(-np.pi, np.pi), rng.uniform(1.0, 2.0), rng.uniform(0.5, 1.5)
        target = np.asarray(cls.light_target)
        key = target + [reach * np.cos(azimuth), reach * np.sin(azimuth), height]
        warm = rng.uniform(-0.12, 0.12)
        brightness = rng.uniform(0.5, 0.9)
        key_colour = np.clip(brightness * np.array([1 + warm, 1.0, 1 - warm]), 0, 1)

        def colour(low: float, high: float) -> Vec3:
            return tuple(rng.uniform(low, high, 3).round(3).tolist())

        skin = np.array([0.9, 0.7, 0.55]) * rng.uniform(0.45, 1.0)
        return cls(
            key_light=tuple(key.round(3).tolist()),
            key_colour=tuple(key_colour.round(3).tolist()),
            fill_colour=tuple(np.full(3, rng.uniform(0.1, 0.35)).round(3).tolist()),
            headlight=float(rng.uniform(0.1, 0.35)),
            floor_colours=(colour(0.1, 0.6), colour(0.1, 0.6)),
            sky_colours=(colour(0.3, 0.9), colour(0.05, 0.4)),
            bench_colour=colour(0.35, 0.8),
            skin_colour=tuple(skin.round(3).tolist()),
            sleeve_colour=colour(0.05, 0.7),
            marker_radius=marker_radius,
        )

    def decoration(self, params: CableSceneParams | RakeSceneParams, *, floor_z: float = -0.8) -> Decoration:
        """The MJCF of this appearance for the scene of ``params``.

        Adds a marker on each of the object's keypoints, a camera ``rgbd`` (placed and given
        its intrinsics by the renderer), the hand mocap body ``hand``, a floor at ``floor_z``
        [m] and a sky. The robot's flange is not drawn (in a demonstration a hand holds the
        object), and the cable's plug is drawn as its marker on a slim housing (its box would
        hide the marker at its centre).
        """
        f1, f2 = self.floor_colours
        s1, s2 = self.sky_colours
        asset = (
            f'<texture name="floor" type="2d" builtin="checker" rgb1="{_fmt(f1)}" rgb2="{_fmt(f2)}" '
            'width="256" height="256"/>'
            '<material name="floor" texture="floor" texrepeat="6 6" reflectance="0"/>'
            f'<texture name="sky" type="skybox" builtin="gradient" rgb1="{_fmt(s1)}" rgb2="{_fmt(s2)}" '
            'width="128" height="128"/>'
            + "".join(
                f'<material name="marker{i}" rgba="{_fmt(c)} 1" specular="0.3" shininess="0.3" '
                'emission="0.25"/>'
                for i, c in enumerate(MARKER_COLOURS)
            )
            + f'<material name="skin" rgba="{_fmt(self.skin_colour)} 1" specular="0.2"/>'
            f'<material name="sleeve" rgba="{_fmt(self.sleeve_colour)} 1" specular="0.05"/>'
        )
        target = np.asarray(self.light_target)
        key = np.asarray(self.key_light)
        fill = 2 * target - key * [1.0, 1.0, -1.0]  # across the target, as high up
        lights = "".join(
            f'<light name="{name}" pos="{_fmt(pos)}" dir="{_fmt(target - pos)}" diffuse="{_fmt(colour)}" '
            f'castshadow="false" cutoff="60" exponent="2"/>'
            for name, pos, colour in (("key", key, self.key_colour), ("fill", fill, self.fill_colour))
        )  # fmt: skip
        world = (
            f'<geom name="floor" type="plane" size="5 5 0.1" pos="0 0 {floor_z:.9g}" material="floor" '
            f"{NO_COLLISION}/>"
            '<camera name="rgbd" mode="fixed" pos="0 0 1" resolution="640 480" sensorsize="0.0064 0.0048" '
            'focalpixel="600 600" principalpixel="0 0"/>'
            f'<body name="hand" mocap="true" pos="{_fmt(HAND_AWAY)}">{_hand_geoms()}</body>'
        )
        markers = "".join(
            f'<geom name="marker{i}" type="sphere" size="{self.marker_radius:.9g}" pos="{_fmt(p)}" '
            f'material="marker{i % len(MARKER_COLOURS)}" {NO_COLLISION} mass="0"/>'
            for i, p in enumerate(np.asarray(params.keypoints_in_object, dtype=float))
        )
        hidden: tuple[str, ...] = ("tcp",)  # the robot's flange: a hand holds the object here
        if isinstance(params, CableSceneParams):
            hidden += ("plug",)
            markers += (
                f'<geom name="plug_housing" type="cylinder" fromto="0 0 {-0.8 * self.marker_radius:.9g} '
                f'0 0 -0.11" size="{0.45 * self.marker_radius:.9g}" rgba=".1 .1 .1 1" {NO_COLLISION} '
                'mass="0"/>'
            )
        visual = (
            '<quality offsamples="2" shadowsize="0"/>'
            f'<headlight ambient="0.15 0.15 0.15" diffuse="{_fmt([self.headlight] * 3)}" specular="0 0 0"/>'
        )
        return Decoration(visual, asset, lights, world, markers, hidden)


def _hand_geoms() -> str:
    """Palm, four fingers, thumb, forearm and sleeve, in the hand frame: the palm's centre at the
    origin, fingers along +x, the forearm along -x, the palm's back facing +z."""
    skin, sleeve = f'material="skin" {NO_COLLISION}', f'material="sleeve" {NO_COLLISION}'
    fingers = "".join(
        f'<geom type="capsule" fromto="0.045 {y:.3f} 0 0.095 {y:.3f} -0.01" size="0.009" {skin}/>'
        for y in (-0.027, -0.009, 0.009, 0.027)
    )
    return (
        f'<geom type="ellipsoid" size="0.05 0.042 0.016" {skin}/>{fingers}'
        f'<geom type="capsule" fromto="0.0 0.04 0 0.04 0.07 -0.01" size="0.011" {skin}/>'
        f'<geom type="capsule" fromto="-0.05 0 0 -0.16 0 0.01" size="0.03" {skin}/>'
        f'<geom type="capsule" fromto="-0.16 0 0.01 -0.33 0 0.03" size="0.042" {sleeve}/>'
    )


def hand_pose(
    params: CableSceneParams | RakeSceneParams, T_object_in_base: np.ndarray, t: float
) -> np.ndarray:
    """(4, 4) base [m] the demonstrator's hand holding the object at time ``t`` [s].

    Cable: the fingers hold the plug's housing 9 cm above the marker, the palm upright, the
    forearm reaching out horizontally, swinging slowly about the vertical (+-115 deg over 9 s),
    so that it passes in front of the plug now and then. Rake: the hand holds the handle at its
    end, the fingers across it, the forearm leaving to the side (67-113 deg from the handle,
    3-26 deg up), so that it passes in front of the handle's keypoint now and then.

    Parameters
    ----------
    params : the scene
    T_object_in_base : (4, 4) the object's pose [m]
    t : [s] time in the demonstration
    """
    T = np.asarray(T_object_in_base, dtype=float)
    up = np.array([0.0, 0.0, 1.0])
    if isinstance(params, CableSceneParams):
        grip = T[:3, :3] @ [0.0, 0.0, -0.09] + T[:3, 3]  # on the housing, 9 cm above the plug
        azimuth = 2.0 * np.sin(2 * np.pi * t / 9.0)
        outward = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
        palm, back = grip + 0.04 * outward, np.cross(up, outward)  # the palm upright
    else:
        end = T[:3, :3] @ (0.95 * params.handle_end_in_object) + T[:3, 3]
        along = T[:3, :3] @ params.handle_end_in_object
        heading = np.arctan2(along[1], along[0]) - np.pi / 2 + 0.4 * np.sin(2 * np.pi * t / 7.0)
        rise = 0.25 + 0.2 * np.sin(2 * np.pi * t / 5.0)  # the forearm rises 3-26 deg
        outward = np.array([np.cos(rise) * np.cos(heading), np.cos(rise) * np.sin(heading), np.sin(rise)])
        palm, back = end + 0.03 * outward + 0.02 * up, up  # fingers wrapped across the handle
    x = -outward
    z = back - (back @ x) * x
    z /= np.linalg.norm(z)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = palm
    return pose
