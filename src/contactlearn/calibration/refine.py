"""The joint refinement of a wrist camera's calibration: intrinsics, distortion, hand-eye and the
board's pose, by the likelihood of every corner found and every TCP pose reported.

:func:`~.hand_eye.calibrate_hand_eye` solves ``X = T_camera_in_tcp`` algebraically from the
motions between views (``AX = XB``), on the board pose each view gives alone (through the
intrinsics of ``calibrateCamera``), and takes the TCP poses as exact. The refinement starts there
and minimises, with ``scipy.optimize.least_squares`` (Levenberg-Marquardt) over
``cv2.projectPoints``, the corners' reprojection errors with each view's camera placed by the robot,
``T_tcp_in_base[i] @ C[i] @ X``, the board fixed at ``Z = T_board_in_base``, together with small
corrections ``C[i]`` of the reported TCP poses: each residual over its noise (the corners',
estimated from ``calibrateCamera``'s error; the robot's, given). That is the maximum-likelihood
calibration under both noises (Gaussian, independent): a bundle adjustment with the TCP poses as
measurements, not as truth.

Why both: the robot's 0.1 mm and 0.01° put a board 0.5 m away 0.15 px off per coordinate, 3 times
a rendered corner's noise. Taking the TCP poses as exact (no ``C[i]``) then pulls the intrinsics
to fit the robot's noise (in the simulator the principal point came out up to 5 px off, the
hand-eye up to 0.5°); leaving the views free (``calibrateCamera``) ignores what the robot knows.
Measured in the simulator (docs/calibration.md): the hand-eye's translation error halves, its
rotation's worst case falls with the principal point's. The hand-eye rotation cannot be better than
the principal point: a principal point ``d`` px off turns the optical frame by ``d / f`` rad, and
the rays through the image, in the TCP frame, stay where they were.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..camera import PinholeCamera, import_cv2
from ..errors import CalibrationError
from ..geometry import invert_pose, pose_from_rotation_translation
from .board import Board, Detection
from .intrinsics import DistortionModel

Array = NDArray[np.float64]

#: How many of the camera's distortion coefficients each model lets the refinement move (the
#: others stay at 0: k3 with "plumb_bob", as in calibrateCamera).
FREE_COEFFICIENTS: dict[DistortionModel, int] = {
    "plumb_bob": 4,
    "plumb_bob_k3": 5,
    "rational_polynomial": 8,
    "none": 0,
}
#: The robot's reported TCP poses' noise, per axis: 0.1 mm and 0.01° (a good arm's repeatability).
TCP_NOISE = (1e-4, float(np.radians(0.01)))
#: Evaluations of the residuals the solver may take, per free parameter (it stops far earlier:
#: started at the OpenCV solution, it converges in a few iterations).
_EVALUATIONS = 10


@dataclass(frozen=True)
class Refinement:
    """The joint refinement of a calibration (:func:`refine_calibration`).

    Attributes
    ----------
    camera : PinholeCamera
        The refined intrinsics, distortion and ``T_camera_in_tcp``.
    T_board_in_base : (4, 4) [m]
        The refined board pose in the base frame.
    initial : PinholeCamera
        Where it started: ``calibrateCamera``'s intrinsics and the algebraic hand-eye.
    T_board_in_base_initial : (4, 4) [m]
    rms_initial, rms : float [px]
        Reprojection error of all corners, each view's camera placed by its TCP pose, before and after.
    view_rms : (N,) [px]
        After, per view.
    T_board_in_camera : (N, 4, 4) [m]
        The board's pose in each view, by ``cv2.solvePnP`` through the refined intrinsics.
    tcp_correction : (2,) [m], [rad]
        RMS per axis of the corrections of the reported TCP poses, translation and rotation.
    pixel_noise : float [px]
        The corners' noise per coordinate that weighed them.
    tcp_noise : ([m], [rad])
        The TCP poses' noise per axis that weighed them.
    intrinsics : bool
        Whether the intrinsics and distortion were refined too (else held at ``initial``'s).
    converged : bool
        Whether the solver met its tolerances (else it ran out of evaluations).
    evaluations : int
        Evaluations of the residuals.
    """

    camera: PinholeCamera
    T_board_in_base: Array
    initial: PinholeCamera
    T_board_in_base_initial: Array
    rms_initial: float
    rms: float
    view_rms: Array
    T_board_in_camera: Array
    tcp_correction: Array
    pixel_noise: float
    tcp_noise: tuple[float, float]
    intrinsics: bool
    converged: bool
    evaluations: int


def refine_calibration(
    detections: Sequence[Detection],
    board: Board,
    camera: PinholeCamera,
    T_tcp_in_base: Array,
    T_board_in_base: Array,
    *,
    pixel_noise: float,
    tcp_noise: tuple[float, float] = TCP_NOISE,
    distortion: DistortionModel = "plumb_bob",
    intrinsics: bool = True,
) -> Refinement:
    """Refine ``T_camera_in_tcp``, ``T_board_in_base`` and the intrinsics by the reprojection error.

    Minimises, over ``X = T_camera_in_tcp``, ``Z = T_board_in_base``, (with ``intrinsics``) fx,
    fy, cx, cy and the free distortion coefficients, and a small correction ``C[i]`` of each
    reported TCP pose, the sum of the squared pixel distances between the corners found in each
    view and the board's corners projected by ``cv2.projectPoints`` through the camera at
    ``T_tcp_in_base[i] @ C[i] @ X``, over ``pixel_noise`` squared, and of the corrections' squared
    rotation and translation over ``tcp_noise`` squared (scipy's Levenberg-Marquardt, with the
    derivatives of ``cv2.projectPoints`` chained through the poses).

    Parameters
    ----------
    detections : the board's corners in each of the N views
    board : the board they show
    camera : the starting intrinsics and distortion, with ``T_camera_in_tcp`` (the algebraic one)
    T_tcp_in_base : (N, 4, 4) TCP pose in the base frame at each view, as the robot reported it [m]
    T_board_in_base : (4, 4) the starting board pose in the base frame [m]
    pixel_noise : [px] the corners' noise per coordinate (standard deviation)
    tcp_noise : ([m], [rad]) the reported TCP poses' noise per axis (standard deviations)
    distortion : the lens model the camera was calibrated with (which coefficients may move)
    intrinsics : refine the intrinsics and distortion too (else only the poses)
    """
    cv2 = import_cv2("refining the hand-eye calibration")
    if not (0.0 < pixel_noise < np.inf and all(0.0 < v < np.inf for v in tcp_noise)):
        msg = f"calibration: refinement: expected positive noises, got {pixel_noise!r} px and {tcp_noise!r}"
        raise CalibrationError(msg)
    free = FREE_COEFFICIENTS[distortion] if intrinsics else -1
    problem = _Problem(detections, board, camera, np.asarray(T_tcp_in_base), np.asarray(T_board_in_base),
                       free, pixel_noise, tcp_noise)  # fmt: skip
    start = problem.start()
    residuals, jacobian = (lambda p: problem.residuals(cv2, p)), (lambda p: problem.jacobian(cv2, p))
    fit = least_squares(residuals, start, jac=jacobian, method="lm", x_scale="jac",
                        max_nfev=_EVALUATIONS * len(start))  # fmt: skip
    found, Z = problem.unpack(fit.x)
    before, after = problem.pixel_errors(cv2, start), problem.pixel_errors(cv2, fit.x)
    view_rms = np.array([_rms(after[rows]) for rows in problem.rows])
    corrections = fit.x[problem.n_global :].reshape(-1, 2, 3)  # rotation, translation per view
    return Refinement(
        camera=found,
        T_board_in_base=Z,
        initial=camera,
        T_board_in_base_initial=np.asarray(T_board_in_base, dtype=np.float64),
        rms_initial=_rms(before),
        rms=_rms(after),
        view_rms=view_rms,
        T_board_in_camera=_board_poses(cv2, detections, board, found, T_tcp_in_base, Z),
        tcp_correction=np.sqrt(np.mean(corrections**2, axis=(0, 2)))[::-1],
        pixel_noise=float(pixel_noise),
        tcp_noise=(float(tcp_noise[0]), float(tcp_noise[1])),
        intrinsics=intrinsics,
        converged=bool(fit.status > 0),
        evaluations=int(fit.nfev),
    )


class _Problem:
    """The corners of all views stacked, and the parameters: the corrections of X and Z (rotation
    vector [rad], translation [m], in their own frames), fx, fy, cx, cy and the free coefficients
    (with the intrinsics), then each view's correction of its TCP pose (in the TCP frame).

    The residuals are the corners' pixel errors over ``pixel_noise`` and the TCP corrections over
    the robot's noise (``tcp_noise``: [m], [rad] per axis): their sum of squares is the negative
    log-likelihood of both noises (Gaussian, independent).
    """

    def __init__(self, detections, board, camera, T_tcp_in_base, T_board_in_base, n_coefficients,
                 pixel_noise, tcp_noise):  # fmt: skip
        self.camera, self.X, self.Z = camera, camera.T_camera_in_tcp, T_board_in_base
        self.n_coefficients = n_coefficients
        self.n_views = len(detections)
        self.n_global = 12 + (4 + n_coefficients if n_coefficients >= 0 else 0)
        self.objects = np.concatenate([board.corners[d.ids] for d in detections])
        self.pixels = np.concatenate([d.pixels for d in detections])
        self.view = np.concatenate([np.full(len(d.ids), i) for i, d in enumerate(detections)])
        ends = np.cumsum([len(d.ids) for d in detections])
        self.rows = [np.arange(a, b) for a, b in zip(np.r_[0, ends[:-1]], ends, strict=True)]
        self.base_in_tcp = invert_pose(T_tcp_in_base)
        lens = np.zeros(max(5, 0 if camera.distortion is None else len(camera.distortion)))
        if camera.distortion is not None:
            lens[: len(camera.distortion)] = camera.distortion
        self.lens = lens
        self.pixel_noise = pixel_noise
        position, rotation = tcp_noise
        self.tcp_scale = np.tile([rotation] * 3 + [position] * 3, self.n_views)

    def start(self) -> Array:
        c = self.camera
        intrinsics = [c.fx, c.fy, c.cx, c.cy, *self.lens[: self.n_coefficients]]
        if self.n_coefficients < 0:
            intrinsics = []
        return np.concatenate([np.zeros(12), intrinsics, np.zeros(6 * self.n_views)])

    def _poses(self, p: Array) -> tuple[Array, Array]:
        return self.X @ _correction(p[:6]), self.Z @ _correction(p[6:12])

    def _lens(self, p: Array) -> tuple[Array, Array]:
        c = self.camera
        if self.n_coefficients < 0:
            return c.matrix, self.lens
        fx, fy, cx, cy = p[12:16]
        lens = self.lens.copy()
        lens[: self.n_coefficients] = p[16 : self.n_global]
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), lens

    def pixel_errors(self, cv2, p: Array) -> Array:
        """(M, 2) [px] projected minus found, corner by corner."""
        X, Z = self._poses(p)
        K, lens = self._lens(p)
        tcp = self.n_global + np.arange(6 * self.n_views).reshape(-1, 6)
        corrections = _correction(p[tcp])  # (N, 4, 4) the true TCP in the reported one
        board_in_camera = invert_pose(X) @ invert_pose(corrections) @ self.base_in_tcp @ Z  # (N, 4, 4)
        T = board_in_camera[self.view]
        points = np.einsum("mij,mj->mi", T[:, :3, :3], self.objects) + T[:, :3, 3]
        uv, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, lens)
        return uv.reshape(-1, 2) - self.pixels

    def jacobian(self, cv2, p: Array) -> Array:
        """(2 M + 6 N, P) the residuals' derivatives: ``cv2.projectPoints``' own of the pixels by
        the points in the optical frame and by the intrinsics, chained with the points' by the
        pose corrections (each correction ``E(w, v) = [R(w), v]`` of a pose ``A`` moves a point
        ``A E q`` by ``A [-R(w) [q]x J_r(w), I]``, ``J_r`` the rotation's right Jacobian)."""
        n, g = self.n_views, self.n_global
        K, lens = self._lens(p)
        (wa, va), (wb, vb) = (p[0:3], p[3:6]), (p[6:9], p[9:12])
        tcp = p[g:].reshape(-1, 6)
        Ra, Rb, Rc = _rotations(wa), _rotations(wb), _rotations(tcp[:, :3])  # (3, 3), (3, 3), (N, 3, 3)
        Z0R, X0 = self.Z[:3, :3], self.X
        q = np.einsum("ij,mj->mi", Rb, self.objects) + vb  # in the uncorrected board frame
        Q = q @ Z0R.T + self.Z[:3, 3]  # base
        base_in_tcp = self.base_in_tcp[self.view]
        y = np.einsum("mij,mj->mi", base_in_tcp[:, :3, :3], Q) + base_in_tcp[:, :3, 3]  # reported TCP
        Rcm = Rc[self.view]
        W = np.einsum("mji,mj->mi", Rcm, y - tcp[self.view, 3:])  # true TCP
        u = W @ X0[:3, :3] + (-X0[:3, :3].T @ X0[:3, 3]) - va  # in the uncorrected camera frame
        points = u @ Ra  # Ra.T u
        uv, J = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, lens)
        G = J[:, 3:6].reshape(-1, 2, 3)  # d pixel / d point
        out = np.zeros((2 * len(points) + 6 * n, len(p)))
        pixels = out[: 2 * len(points)]
        Ma = Ra.T @ X0[:3, :3].T  # d point / d W
        # X's correction: points = Ra.T (X0^-1 W - va)
        pixels[:, 0:3] = _chain(G, np.einsum("ij,mjk,kl->mil", Ra.T, _skew(u), _left_jacobian(wa)))
        pixels[:, 3:6] = _chain(G, np.broadcast_to(-Ra.T, (len(points), 3, 3)))
        # Z's correction: Q = Z0 (Rb p + vb)
        dpdQ = np.einsum("ij,mkj,mkl->mil", Ma, Rcm, base_in_tcp[:, :3, :3])  # Ma Rc.T base_in_tcp
        turn = -np.einsum("ij,jk,mkl,ln->min", Z0R, Rb, _skew(self.objects), _right_jacobian(wb))
        pixels[:, 6:9] = _chain(G, dpdQ @ turn)
        pixels[:, 9:12] = _chain(G, dpdQ @ Z0R)
        if self.n_coefficients >= 0:
            pixels[:, 12:16] = J[:, 6:10]
            pixels[:, 16:g] = J[:, 10 : 10 + self.n_coefficients]
        # the TCP corrections: W = Rc.T (y - vc)
        jl = _left_jacobian(tcp[:, :3])[self.view]
        rotation = np.einsum("ij,mkj,mkl,mln->min", Ma, Rcm, _skew(y - tcp[self.view, 3:]), jl)
        columns = np.repeat(g + 6 * self.view[:, None] + np.arange(6), 2, axis=0)  # (2 M, 6)
        block = np.concatenate([_chain(G, rotation), _chain(G, -Ma @ Rcm.transpose(0, 2, 1))], axis=1)
        pixels[np.arange(2 * len(points))[:, None], columns] = block
        pixels /= self.pixel_noise
        out[2 * len(points) :, g:] = np.diag(1.0 / self.tcp_scale)
        return out

    def residuals(self, cv2, p: Array) -> Array:
        """(2 M + 6 N,) the pixel errors and the TCP corrections, each over its noise."""
        pixels = self.pixel_errors(cv2, p).ravel() / self.pixel_noise
        return np.concatenate([pixels, p[self.n_global :] / self.tcp_scale])

    def unpack(self, p: Array) -> tuple[PinholeCamera, Array]:
        X, Z = self._poses(p)
        K, lens = self._lens(p)
        n = 0 if self.camera.distortion is None else len(self.camera.distortion)
        fx, fy, cx, cy = (float(v) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
        camera = replace(self.camera, fx=fx, fy=fy, cx=cx, cy=cy, distortion=lens[:n] if n else None,
                         T_camera_in_tcp=X)  # fmt: skip
        return camera, Z


def _board_poses(cv2, detections, board, camera, T_tcp_in_base, T_board_in_base) -> Array:
    """(N, 4, 4) [m] the board's pose in each view alone (``cv2.solvePnP`` through ``camera``,
    started where the robot places it)."""
    guess = invert_pose(np.asarray(T_tcp_in_base) @ camera.T_camera_in_tcp) @ T_board_in_base
    lens = np.zeros(5) if camera.distortion is None else camera.distortion
    poses = []
    for detection, T in zip(detections, guess, strict=True):
        rvec, tvec = cv2.Rodrigues(T[:3, :3])[0], T[:3, 3].copy()
        corners = board.corners[detection.ids]
        _, rvec, tvec = cv2.solvePnP(corners, detection.pixels, camera.matrix, lens, rvec, tvec,
                                     useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)  # fmt: skip
        poses.append(pose_from_rotation_translation(cv2.Rodrigues(rvec)[0], tvec.ravel()))
    return np.array(poses)


def _rotations(w: Array) -> Array:
    """(..., 3, 3) the rotations of rotation vectors (..., 3) [rad]."""
    return Rotation.from_rotvec(w).as_matrix()


def _skew(v: Array) -> Array:
    """(..., 3, 3) ``[v]x`` of (..., 3) vectors."""
    x, y, z = np.moveaxis(np.asarray(v), -1, 0)
    zero = np.zeros_like(x)
    return np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )


def _right_jacobian(w: Array) -> Array:
    """(..., 3, 3) SO(3)'s right Jacobian at rotation vectors (..., 3): ``R(w + d) = R(w) R(J_r d)``."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (safe - np.sin(safe)) / safe**3)
    W = _skew(w)
    return np.eye(3) - a * W + b * (W @ W)


def _left_jacobian(w: Array) -> Array:
    """(..., 3, 3) the right Jacobian of the inverse rotation: ``R(w + d).T = R(J_l d).T R(w).T``
    (``J_r(-w)``)."""
    return _right_jacobian(-np.asarray(w, dtype=np.float64))


def _chain(G: Array, D: Array) -> Array:
    """(2 M, 3) ``G @ D`` per point, (M, 2, 3) by (M, 3, 3), rows stacked as the residuals'."""
    return np.einsum("mij,mjk->mik", G, D).reshape(-1, D.shape[-1])


def _correction(p: Array) -> Array:
    """(..., 4, 4) the poses of rotation vectors ``p[..., :3]`` [rad], translations ``p[..., 3:]`` [m]."""
    return pose_from_rotation_translation(Rotation.from_rotvec(p[..., :3]).as_matrix(), p[..., 3:])


def _rms(errors: Array) -> float:
    """[px] root mean square distance of (M, 2) pixel errors."""
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))
