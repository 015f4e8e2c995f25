"""Scene parameters and MuJoCo XML built from them (no MuJoCo import here).

Frames: the robot base frame is the world frame, z up, metres and radians. Each scene holds
the same simulated robot (see :func:`robot_xml`): a mocap body ``tcp_target`` that the
controller's pose target moves, a free body ``tcp`` (the flange) welded to it, and the held
``object`` rigidly behind the wrist F/T sensor site ``ft`` (at the TCP origin, TCP axes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ContactLearnError
from ..geometry import invert_pose, pose_from_rotation_translation

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Decoration:
    """MJCF that only a camera sees, added to a scene's (see :mod:`.appearance`): none of it
    collides or weighs anything, so the physics of a decorated scene is the plain one's.

    Attributes
    ----------
    visual : inside ``<visual>`` (quality, headlight)
    asset : inside ``<asset>`` (textures, materials)
    lights : replaces the scene's two lights
    world : added to the world body (floor, sky, a hand, boards)
    object : added to the held object's body (keypoint markers), object frame
    hidden : names of the scene's geoms the camera does not see (drawn otherwise here)
    """

    visual: str = ""
    asset: str = ""
    lights: str | None = None
    world: str = ""
    object: str = ""
    hidden: tuple[str, ...] = ()


#: TCP orientation of the home pose: tool z axis pointing down (x forward, y mirrored).
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
#: Physics timestep [s]: one step per control step at 500 Hz.
TIMESTEP = 0.002


def _fmt(values) -> str:
    return " ".join(f"{v:.9g}" for v in np.ravel(values))


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix, via scipy."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def _pose_attrs(T: np.ndarray) -> str:
    return f'pos="{_fmt(T[:3, 3])}" quat="{_fmt(_quat_wxyz(T[:3, :3]))}"'


def _rot_xy(tilt: tuple[float, float]) -> np.ndarray:
    """Rotation by ``tilt[0]`` about base x, then ``tilt[1]`` about base y (extrinsic XY)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("XY", tilt).as_matrix()


# --- cable -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class CableSceneParams:
    """A plug on a cable clamped to the workbench and routed through two pivots (eyelets).

    The cable runs ``anchor -> pivot0 -> plug``; once hooked onto pivot 1 it runs
    ``anchor -> pivot0 -> pivot1 -> plug``. Its length is ``|anchor - pivot0| + radius0``, so
    taut the plug moves on a sphere of ``radius0`` about pivot 0, hooked on one of
    ``radius0 - |pivot1 - pivot0|`` about pivot 1.

    Attributes
    ----------
    pivot0 : (3,) base [m]
        Back pivot; default the measured one of the real cell.
    pivot1 : (3,) base [m]
        Front pivot (the hook).
    radius0 : [m]
        Cable length from pivot 0 to the plug.
    anchor_offset : (3,) base [m]
        Cable clamp relative to pivot 0.
    bench_z : [m]
        Workbench surface height (visual only; nothing collides in this scene).
    plug_mass : [kg]
    plug_in_tcp : [m]
        The plug sits this far along the TCP z axis (the cable object of the real cell).
    """

    pivot0: Vec3 = (-0.312, -0.365, -0.037)
    pivot1: Vec3 = (-0.260, -0.496, -0.037)
    radius0: float = 0.28
    anchor_offset: Vec3 = (0.0, 0.16, -0.023)
    bench_z: float = -0.06
    plug_mass: float = 0.05
    plug_in_tcp: float = 0.128

    #: ``sample`` ranges: pivot 0 offset [m] per axis, radius0 [m], pivot distance [m],
    #: pivot-1 azimuth offset [rad] about z.
    PIVOT0_RANGE = (0.05, 0.05, 0.02)
    RADIUS0_RANGE = (0.24, 0.32)
    PIVOT_DISTANCE_RANGE = (0.11, 0.15)
    PIVOT1_AZIMUTH_RANGE = (-0.35, 0.35)

    def __post_init__(self) -> None:
        if not self.radius1 >= 0.05:
            msg = (
                f"CableSceneParams: radius0 - |pivot1 - pivot0| = {self.radius1:.3f} m; "
                "expected a cable at least 0.05 m longer than the pivot distance"
            )
            raise ContactLearnError(msg)

    @classmethod
    def sample(cls, seed: int) -> CableSceneParams:
        """A varied scene: pivot 0 moved by up to ``PIVOT0_RANGE``, radius0 in ``RADIUS0_RANGE``,
        pivot 1 at a distance in ``PIVOT_DISTANCE_RANGE`` from pivot 0 in a horizontal direction
        turned by ``PIVOT1_AZIMUTH_RANGE`` from the default's."""
        rng = np.random.default_rng(seed)
        base = cls()
        p0 = np.asarray(base.pivot0) + rng.uniform(-1, 1, 3) * cls.PIVOT0_RANGE
        u = np.asarray(base.pivot1) - np.asarray(base.pivot0)
        azimuth = np.arctan2(u[1], u[0]) + rng.uniform(*cls.PIVOT1_AZIMUTH_RANGE)
        distance = rng.uniform(*cls.PIVOT_DISTANCE_RANGE)
        p1 = p0 + distance * np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
        return cls(
            pivot0=tuple(p0.tolist()),
            pivot1=tuple(p1.tolist()),
            radius0=float(rng.uniform(*cls.RADIUS0_RANGE)),
        )

    @property
    def anchor(self) -> np.ndarray:
        """(3,) base [m] cable clamp."""
        return np.asarray(self.pivot0) + np.asarray(self.anchor_offset)

    @property
    def pivot_distance(self) -> float:
        return float(np.linalg.norm(np.subtract(self.pivot1, self.pivot0)))

    @property
    def radius1(self) -> float:
        """[m] cable length from pivot 1 to the plug when hooked."""
        return self.radius0 - self.pivot_distance

    @property
    def cable_length(self) -> float:
        """[m] total cable length, clamp to plug."""
        return float(np.linalg.norm(self.anchor - np.asarray(self.pivot0))) + self.radius0

    @property
    def T_object_in_tcp(self) -> np.ndarray:
        """(4, 4) plug frame in the TCP frame."""
        return pose_from_rotation_translation(np.eye(3), [0.0, 0.0, self.plug_in_tcp])

    @property
    def keypoints_in_object(self) -> np.ndarray:
        """(1, 3) object [m]: the plug's single keypoint, at the plug origin."""
        return np.zeros((1, 3))

    def to_xml(self, decoration: Decoration | None = None) -> str:
        """MJCF of the scene: bench, pivots, two limited spatial tendons and the robot (and
        ``decoration``, for a camera)."""
        p0, p1, a = np.asarray(self.pivot0), np.asarray(self.pivot1), self.anchor
        bench_centre = (p0 + p1) / 2 + [0.0, -0.1, 0.0]
        posts = "".join(
            f'<geom name="post{i}" type="cylinder" fromto="{_fmt([p[0], p[1], self.bench_z])} '
            f'{_fmt(p)}" size="0.006" {NO_COLLISION} rgba=".3 .3 .35 1"/>'
            f'<site name="pivot{i}" pos="{_fmt(p)}" size="0.009" rgba=".9 .6 .1 1"/>'
            for i, p in enumerate((p0, p1))
        )
        plug = (
            f'<inertial pos="0 0 0" mass="{self.plug_mass}" diaginertia="1e-5 1e-5 1e-5"/>'
            f'<geom name="plug" type="box" size="0.012 0.008 0.02" {NO_COLLISION} '
            'rgba=".1 .1 .1 1"/><site name="plug" size="0.004"/>'
        )
        cable_sites = {
            "cable0": ("anchor", "pivot0", "plug"),
            "cable1": ("anchor", "pivot0", "pivot1", "plug"),
        }
        tendons = "".join(
            f'<spatial name="{name}" limited="true" range="0 {self.cable_length:.9g}" '
            f'width="0.003" rgba=".1 .3 .9 1" solreflimit="{CABLE_SOLREF}" '
            f'solimplimit="{CABLE_SOLIMP}">' + "".join(f'<site site="{s}"/>' for s in sites) + "</spatial>"
            for name, sites in cable_sites.items()
        )
        world = (
            f'<geom name="bench" type="box" size="0.35 0.35 0.01" {NO_COLLISION} '
            f'pos="{_fmt(bench_centre[:2])} {self.bench_z - 0.01:.9g}" rgba=".75 .65 .5 1"/>'
            f'<site name="anchor" pos="{_fmt(a)}" size="0.01" rgba=".2 .2 .2 1"/>{posts}'
        )
        home = cable_home_tcp(self)
        tendon = f"<tendon>{tendons}</tendon>"
        return robot_xml("cable", world, plug, home, self.T_object_in_tcp, tendon, decoration)


#: Cable limit as (time constant [s], damping ratio) and impedance: stretches < 1 mm at 100 N.
CABLE_SOLREF = "0.004 1"
CABLE_SOLIMP = "0.99 0.999 0.001"
NO_COLLISION = 'contype="0" conaffinity="0"'


def cable_home_tcp(params: CableSceneParams) -> np.ndarray:
    """(4, 4) TCP in base of the start pose: plug slack, 0.6 radius0 in front of pivot 0."""
    u = np.subtract(params.pivot1, params.pivot0)
    direction = u / np.linalg.norm(u) + [0.0, 0.0, 0.6]
    plug = np.asarray(params.pivot0) + 0.6 * params.radius0 * direction / np.linalg.norm(direction)
    T_object = pose_from_rotation_translation(TOOL_DOWN, plug)
    return T_object @ invert_pose(params.T_object_in_tcp)


# --- rake ------------------------------------------------------------------------------------


#: (3,) object [m] where the rake's handle leaves the head (the middle of its height).
HANDLE_START_IN_OBJECT = np.array([0.0, 0.0, 0.02])


@dataclass(frozen=True)
class RakeSceneParams:
    """A rake whose straight head edge rests on a (tilted) table and is pushed against a border.

    The table frame: origin at ``table_centre`` on the table surface, rotated by ``tilt``; its
    local +y points toward the raised border, whose inner face is ``border_offset`` from the
    centre. The rake frame: origin at the centre of the head edge (a capsule axis), x along the
    edge, y toward the border, z up when the rake lies as designed.

    Attributes
    ----------
    table_centre : (3,) base [m]
        Table surface point below the start of the rake stroke (z is the table height).
    tilt : (2,) [rad]
        Table rotation about base x, then base y.
    border_offset : [m]
        Distance along the table's +y from ``table_centre`` to the border's inner face.
    border_height : [m]
    friction : sliding friction coefficient of the edge on table and border.
    edge_half_length, edge_radius : [m] the head edge capsule.
    handle_length : [m], handle_elevation : [rad]
        The handle runs from the edge centre backward (-y) and up; the TCP holds its end.
    rake_mass : [kg]
    """

    table_centre: Vec3 = (-0.25, -0.48, 0.0)
    tilt: tuple[float, float] = (0.0, 0.0)
    border_offset: float = 0.12
    border_height: float = 0.025
    friction: float = 0.5
    edge_half_length: float = 0.08
    edge_radius: float = 0.004
    handle_length: float = 0.30
    handle_elevation: float = 0.6
    rake_mass: float = 0.3

    #: ``sample`` ranges: table centre xy offset [m], table height [m], tilt per axis [rad],
    #: border offset [m], friction.
    CENTRE_RANGE = 0.03
    HEIGHT_RANGE = (-0.03, 0.05)
    TILT_RANGE = 0.05
    BORDER_RANGE = (0.09, 0.16)
    FRICTION_RANGE = (0.3, 0.8)

    @classmethod
    def sample(cls, seed: int) -> RakeSceneParams:
        """A varied scene: centre moved by up to ``CENTRE_RANGE`` in x and y, height in
        ``HEIGHT_RANGE``, tilt about x and y each within ``+-TILT_RANGE`` (2.9 deg), border
        offset in ``BORDER_RANGE``, friction in ``FRICTION_RANGE``."""
        rng = np.random.default_rng(seed)
        base = cls()
        centre = np.asarray(base.table_centre) + [
            *rng.uniform(-cls.CENTRE_RANGE, cls.CENTRE_RANGE, 2),
            rng.uniform(*cls.HEIGHT_RANGE),
        ]
        return cls(
            table_centre=tuple(centre.tolist()),
            tilt=tuple(rng.uniform(-cls.TILT_RANGE, cls.TILT_RANGE, 2).tolist()),
            border_offset=float(rng.uniform(*cls.BORDER_RANGE)),
            friction=float(rng.uniform(*cls.FRICTION_RANGE)),
        )

    @property
    def T_table_in_base(self) -> np.ndarray:
        """(4, 4) table frame (origin on the surface, z = surface normal) in base."""
        return pose_from_rotation_translation(_rot_xy(self.tilt), self.table_centre)

    @property
    def handle_end_in_object(self) -> np.ndarray:
        """(3,) object [m] end of the handle, where the TCP holds the rake."""
        e = self.handle_elevation
        return self.handle_length * np.array([0.0, -np.cos(e), np.sin(e)])

    @property
    def T_object_in_tcp(self) -> np.ndarray:
        """(4, 4) rake frame in the TCP frame (TCP at the handle end, tool z down)."""
        T_tcp_in_object = pose_from_rotation_translation(TOOL_DOWN, self.handle_end_in_object)
        return invert_pose(T_tcp_in_object)

    @property
    def keypoints_in_object(self) -> np.ndarray:
        """(4, 3) object [m]: three keypoints on the head edge, one on the handle's axis halfway
        along it (where a marker on the handle is seen from every side)."""
        h = self.edge_half_length * 0.75
        middle = 0.5 * (HANDLE_START_IN_OBJECT + self.handle_end_in_object)
        return np.array([[-h, 0, 0], [0, 0, 0], [h, 0, 0], middle])

    def to_xml(self, decoration: Decoration | None = None) -> str:
        """MJCF of the scene: tilted table with a border, the rake, and the robot (and
        ``decoration``, for a camera)."""
        T_table = self.T_table_in_base
        size_y = 0.3
        centre_y = self.border_offset - size_y  # table extends 2 size_y back from the border
        table = pose_from_rotation_translation(np.eye(3), [0.0, centre_y, 0.0])
        border = pose_from_rotation_translation(
            np.eye(3), [0.0, self.border_offset + 0.02, self.border_height / 2]
        )
        friction = f'friction="{self.friction:.9g} 0.005 0.0001"'
        world = (
            f'<body name="table" {_pose_attrs(T_table)}>'
            f'<geom name="table" type="plane" size="0.3 {size_y} 0.01" {_pose_attrs(table)} '
            f'{friction} rgba=".75 .65 .5 1"/>'
            f'<geom name="border" type="box" size="0.3 0.02 {self.border_height / 2:.9g}" '
            f'{_pose_attrs(border)} {friction} rgba=".55 .45 .35 1"/></body>'
        )
        handle_end = self.handle_end_in_object
        L = self.edge_half_length
        rake = (
            f'<inertial pos="{_fmt(handle_end / 2)}" mass="{self.rake_mass}" '
            'diaginertia="3e-3 1e-3 3e-3"/>'
            f'<geom name="edge" type="capsule" fromto="{-L} 0 0 {L} 0 0" '
            f'size="{self.edge_radius}" {friction} rgba=".6 .3 .1 1"/>'
            f'<geom name="head" type="box" pos="0 0 0.022" size="{L} 0.003 0.018" {NO_COLLISION}'
            ' rgba=".6 .3 .1 1"/>'
            f'<geom name="handle" type="capsule" fromto="{_fmt(HANDLE_START_IN_OBJECT)} {_fmt(handle_end)}" '
            f'size="0.008" {NO_COLLISION} rgba=".8 .6 .3 1"/>'
        )
        home = rake_home_tcp(self)
        return robot_xml("rake", world, rake, home, self.T_object_in_tcp, "", decoration)


#: [m] height of the head edge above the table at the rake's start pose.
RAKE_START_HEIGHT = 0.15


def rake_home_tcp(params: RakeSceneParams) -> np.ndarray:
    """(4, 4) TCP in base of the start pose: rake aligned with the table, 15 cm above it."""
    T_table = params.T_table_in_base
    start = pose_from_rotation_translation(np.eye(3), [0.0, -0.1, RAKE_START_HEIGHT])
    return T_table @ start @ invert_pose(params.T_object_in_tcp)


# --- the robot shared by both scenes ---------------------------------------------------------

#: Time constant [s] of the weld of the flange to its target (critically damped).
ROBOT_TIME_CONSTANT = 0.01


#: The scenes' lights, unless a decoration replaces them.
DEFAULT_LIGHTS = """<light pos="0 -0.4 1.5" dir="0 0.2 -1" diffuse=".8 .8 .8"/>
    <light pos="-1 -1 1" dir="1 1 -1" diffuse=".3 .3 .3"/>"""

#: Flange body: mass [kg] and diagonal inertia [kg m^2].
FLANGE_MASS = 0.3
FLANGE_INERTIA = "1e-3 1e-3 1e-3"


def robot_xml(
    name: str,
    world: str,
    object_body: str,
    T_tcp_home: np.ndarray,
    T_object_in_tcp: np.ndarray,
    extra: str,
    decoration: Decoration | None = None,
) -> str:
    """The complete MJCF: ``world`` geoms, the robot flange holding ``object_body``, ``extra``,
    and the camera's ``decoration`` if any.

    The force/torque sensor site ``ft`` lies in the object body at the TCP origin with TCP axes,
    so the sensors read the wrench the flange exerts on the object at the TCP, in TCP axes.
    """
    T_tcp_in_object = invert_pose(T_object_in_tcp)
    deco = decoration or Decoration()
    lights = DEFAULT_LIGHTS if deco.lights is None else deco.lights
    asset = f"\n  <asset>{deco.asset}</asset>" if deco.asset else ""
    return f"""<mujoco model="{name}">
  <compiler angle="radian"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast"/>
  <visual><global offwidth="1280" offheight="960"/>{deco.visual}</visual>{asset}
  <worldbody>
    {lights}
    {world}{deco.world}
    <body name="tcp_target" mocap="true" {_pose_attrs(T_tcp_home)}/>
    <body name="tcp" {_pose_attrs(T_tcp_home)}>
      <freejoint name="tcp"/>
      <inertial pos="0 0 0" mass="{FLANGE_MASS}" diaginertia="{FLANGE_INERTIA}"/>
      <geom type="cylinder" size="0.035 0.02" pos="0 0 -0.02" {NO_COLLISION} rgba=".6 .6 .65 1"/>
      <body name="object" {_pose_attrs(T_object_in_tcp)}>
        {object_body}{deco.object}
        <site name="object" size="0.005" rgba="1 0 0 1"/>
        <site name="ft" {_pose_attrs(T_tcp_in_object)} size="0.005" rgba="0 1 0 1"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <weld name="robot" body1="tcp_target" body2="tcp" relpose="0 0 0 1 0 0 0"
          solref="{ROBOT_TIME_CONSTANT} 1"/>
  </equality>
  {extra}
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>"""
