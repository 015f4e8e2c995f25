"""The whole calibration: board views (+ robot poses) -> camera with intrinsics, distortion and
hand-eye, with the checks a user needs and the uncertainty of the result."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ..camera import PinholeCamera
from ..errors import CalibrationError
from ..geometry import check_poses
from .board import Board, Detection
from .hand_eye import (
    MIN_POSES,
    HandEye,
    HandEyeMethod,
    calibrate_hand_eye,
    hand_eye_with_residuals,
    rotation_spread,
)
from .intrinsics import MIN_VIEWS, DistortionModel, Intrinsics, calibrate_intrinsics, obliquity
from .refine import TCP_NOISE, Refinement, refine_calibration

Array = NDArray[np.float64]

REPORT_FORMAT = "contactlearn.calibration"
REPORT_VERSION = 1

#: Views seen more obliquely than this are dropped: the squares are foreshortened to half their
#: width and less, and the corners blur along the tilt.
MAX_OBLIQUITY = np.radians(60.0)
#: Poses that turn less than this about their second principal axis leave the hand-eye's
#: translation along the first axis to the position noise amplified by 1 / angle / sqrt(N):
#: ~3x for 15 poses at 5° (0.3 mm of noise -> ~1 mm of error): a warning. Below the second,
#: ~30x (~1 cm): the hand-eye is refused.
MIN_ROTATION_SPREAD = np.radians(5.0)
REFUSED_ROTATION_SPREAD = np.radians(0.5)
#: A view whose corners miss the calibrated camera by more than this many times the median view's
#: reprojection error is rejected: a view of M corners with the others' noise varies by about
#: 1/sqrt(2 M) (10 % for 50 corners), so this is no chance; it is a corner mistaken, or something
#: in front of the board. Below OUTLIER_FLOOR [px] (a corner detector's own noise) none is.
OUTLIER_FACTOR = 3.0
OUTLIER_FLOOR = 0.2
#: Fewer views than this get a warning (OpenCV's calibration guide asks for at least 10).
ADVISED_VIEWS = 10
#: The corners' noise the refinement assumes at least [px] (exact synthetic corners have none).
PIXEL_NOISE_FLOOR = 1e-3
#: TCP poses that the refinement corrects by more than this many times the robot's noise (RMS
#: per axis) disagree with the views: the noise given is too small, or the poses are not the
#: images'. At the right noise the corrections' RMS is 0.5-0.9 times it (32 runs in the simulator).
TCP_DISAGREEMENT = 2.0


@dataclass(frozen=True)
class Uncertainty:
    """Standard deviations of the result over bootstrap resamples of the views.

    Attributes
    ----------
    n_samples : int
        Resamples that gave a result.
    intrinsics : dict[str, float]
        Standard deviation of fx, fy, cx, cy [px] and of each distortion coefficient.
    rotation : (3,) [rad] or None
        Of the hand-eye rotation, about the TCP axes.
    translation : (3,) [m] or None
        Of the hand-eye translation, along the TCP axes.
    """

    n_samples: int
    intrinsics: dict[str, float]
    rotation: Array | None = None
    translation: Array | None = None


@dataclass(frozen=True)
class Calibration:
    """The result of :func:`calibrate_camera`.

    Attributes
    ----------
    camera : PinholeCamera
        Intrinsics, distortion, image size and (with robot poses) ``T_camera_in_tcp``: the
        refined ones when the hand-eye was refined, else OpenCV's.
    board : Board
    names : tuple[str, ...]
        The N images, as named in messages.
    detections : tuple[Detection | None, ...]
        The corners found per image (None: board not found).
    rejected : dict[str, str]
        Image name -> why it was not used.
    used : (N,) bool
    intrinsics : Intrinsics
        OpenCV's result on the used views (``rms`` [px], ``view_rms``, ``T_board_in_camera``, ``std``).
    obliquity : (N,) [rad]
        How obliquely each view saw the board; NaN where the board was not found.
    T_tcp_in_base : (N, 4, 4) or None
        The robot poses given.
    hand_eye : HandEye or None
        The hand-eye and the board in the base frame (refined, when ``refinement`` is not None),
        with each view's board against it.
    refinement : Refinement or None
        The joint refinement after OpenCV's solution (:mod:`.refine`), with where it started.
    rotation_spread : (3,) [rad] or None
        :func:`~.hand_eye.rotation_spread` of the used views' TCP poses.
    uncertainty : Uncertainty or None
    warnings : tuple[str, ...]
        What the user should know (too few views, poses too alike in rotation, ...).
    """

    camera: PinholeCamera
    board: Board
    names: tuple[str, ...]
    detections: tuple[Detection | None, ...]
    rejected: dict[str, str]
    used: NDArray[np.bool_]
    intrinsics: Intrinsics
    obliquity: Array
    T_tcp_in_base: Array | None = None
    hand_eye: HandEye | None = None
    refinement: Refinement | None = None
    rotation_spread: Array | None = None
    uncertainty: Uncertainty | None = None
    warnings: tuple[str, ...] = field(default=())

    @property
    def view_rms(self) -> Array:
        """(N,) [px] reprojection error per image; NaN for images not used."""
        return self._per_image(self.intrinsics.view_rms)

    def _per_image(self, values: Array) -> Array:
        out = np.full((len(self.names), *np.shape(values)[1:]), np.nan)
        out[self.used] = values
        return out

    def to_dict(self) -> dict[str, Any]:
        """The calibration report (versioned JSON): what was used, errors, uncertainty, warnings."""
        report: dict[str, Any] = {
            "format": REPORT_FORMAT,
            "version": REPORT_VERSION,
            "board": asdict(self.board),
            "rms_px": self.intrinsics.rms,
            "intrinsics_std": self.intrinsics.std,
            "images": self._image_rows(),
            "warnings": list(self.warnings),
        }
        if self.hand_eye is not None:
            report["hand_eye"] = {
                "method": self.hand_eye.method,
                "refined": self.hand_eye.refined,
                "T_camera_in_tcp": self.hand_eye.T_camera_in_tcp.tolist(),
                "T_board_in_base": self.hand_eye.T_board_in_base.tolist(),
                "rotation_spread_deg": np.degrees(self.rotation_spread).tolist(),
            }
        if self.refinement is not None:
            report["refinement"] = _refinement_report(self.refinement)
        if self.uncertainty is not None:
            u = self.uncertainty
            report["bootstrap"] = {"n_samples": u.n_samples, "intrinsics_std": u.intrinsics}
            if u.rotation is not None:
                report["bootstrap"]["rotation_std_deg"] = np.degrees(u.rotation).tolist()
                report["bootstrap"]["translation_std_mm"] = (u.translation * 1e3).tolist()
        return report

    def _image_rows(self) -> list[dict[str, Any]]:
        rows = []
        residual_mm = residual_deg = np.full(len(self.names), np.nan)
        refined_rms = np.full(len(self.names), np.nan)
        if self.hand_eye is not None:
            residual_mm = self._per_image(self.hand_eye.translation_residual * 1e3)
            residual_deg = self._per_image(np.degrees(self.hand_eye.rotation_residual))
        if self.refinement is not None:
            refined_rms = self._per_image(self.refinement.view_rms)
        for i, name in enumerate(self.names):
            row: dict[str, Any] = {"name": name, "used": bool(self.used[i])}
            if name in self.rejected:
                row["rejected"] = self.rejected[name]
            values = {"rms_px": self.view_rms[i], "refined_rms_px": refined_rms[i],
                      "obliquity_deg": np.degrees(self.obliquity[i]),
                      "board_residual_mm": residual_mm[i], "board_residual_deg": residual_deg[i]}  # fmt: skip
            row |= {key: float(value) for key, value in values.items() if np.isfinite(value)}
            rows.append(row)
        return rows


def find_boards(
    images: Sequence[ArrayLike], board: Board, *, names: Sequence[str] | None = None
) -> tuple[list[Detection | None], tuple[int, int]]:
    """The board's corners in each image (None where it is not found), and the image size.

    Parameters
    ----------
    images : N images (H, W) grey or (H, W, 3) RGB, uint8, all of one size
    names : the images' names in messages (default ``image 0``, ...)

    Returns
    -------
    detections, (width, height) [px]
    """
    names = _names(names, len(images))
    return [board.detect(image) for image in images], _image_size(images, names)


def calibrate_camera(
    detections: Sequence[Detection | None],
    board: Board,
    image_size: tuple[int, int],
    *,
    T_tcp_in_base: ArrayLike | None = None,
    names: Sequence[str] | None = None,
    method: HandEyeMethod = "daniilidis",
    distortion: DistortionModel = "plumb_bob",
    max_obliquity: float = MAX_OBLIQUITY,
    refine: bool = True,
    tcp_noise: tuple[float, float] = TCP_NOISE,
    bootstrap: int = 100,
    random_state: int = 0,
) -> Calibration:
    """Calibrate a camera from views of a board, and a wrist camera's hand-eye from robot poses.

    Parameters
    ----------
    detections : the board's corners in each of N images (:func:`find_boards`), None where not found
    board : the board they show
    image_size : (width, height) [px]
    T_tcp_in_base : (N, 4, 4) TCP pose in the base frame [m] at each image, optional
    names : the images' names in messages (default ``image 0``, ...)
    method : OpenCV's hand-eye method
    distortion : the lens model (see :func:`~.intrinsics.calibrate_intrinsics`)
    max_obliquity : [rad] views that see the board more obliquely are rejected
    refine : with robot poses, refine OpenCV's intrinsics, distortion and hand-eye together by the
        likelihood of the corners and the TCP poses (:func:`~.refine.refine_calibration`)
    tcp_noise : ([m], [rad]) the reported TCP poses' noise per axis, for the refinement
    bootstrap : resamples of the views for the uncertainty (0: none; of the refined result with ``refine``)
    random_state : seeds the resampling

    Raises
    ------
    CalibrationError
        Mismatched image and pose counts, a symmetric checkerboard with robot poses, too few
        views where the board is found, a TCP noise that is not two positive numbers.
    """
    names = _names(names, len(detections))
    tcp_noise = _checked_noise(tcp_noise)
    poses = _checked_poses(T_tcp_in_base, len(detections))
    if poses is not None:
        board.check_numbering()
    detections = tuple(detections)
    used, tilt, rejected, intrinsics = _square_enough_views(
        detections, board, image_size, names, distortion, max_obliquity
    )
    notes = []
    if used.sum() < ADVISED_VIEWS:
        notes.append(f"only {used.sum()} usable views; at least {ADVISED_VIEWS} are advised")
    result = Calibration(intrinsics.camera, board, names, detections, rejected, used, intrinsics, tilt)
    settings = _Settings(method, distortion, refine, tcp_noise)
    if poses is not None:
        result = _with_hand_eye(result, poses, settings, notes)
    if bootstrap > 0:
        result = replace(result, uncertainty=_bootstrap(result, settings, bootstrap, random_state))
    for note in notes:
        warnings.warn(f"calibration: {note}", stacklevel=2)
    return replace(result, warnings=tuple(notes))


def _square_enough_views(detections, board, size, names, distortion, max_obliquity):
    """Which views to use, how obliquely each saw the board, why the others were rejected, and
    the intrinsics from the used ones.

    Rejected in turn: views without the board, views that see it too obliquely, views whose
    corners miss the calibrated camera by far more than the others' (:data:`OUTLIER_FACTOR`).
    """
    rejected = {name: "board not found" for name, d in zip(names, detections, strict=True) if d is None}
    used = np.array([d is not None for d in detections])
    if not used.any():
        msg = (f"calibration: no {board} found in any of the {len(names)} images (is the board spec "
               "right? count squares, not inner corners)")  # fmt: skip
        raise CalibrationError(msg)
    _enough(used, names, "the board is found")
    intrinsics = calibrate_intrinsics(
        [detections[i] for i in np.flatnonzero(used)], board, size, distortion=distortion
    )
    tilt = np.full(len(names), np.nan)
    tilt[used] = obliquity(intrinsics.T_board_in_camera, board)
    limit = np.degrees(max_obliquity)
    steep = used & (tilt > max_obliquity)
    for i in np.flatnonzero(steep):
        rejected[names[i]] = f"board seen {np.degrees(tilt[i]):.0f} degrees obliquely (at most {limit:.0f})"
    used, intrinsics = _without(steep, used, intrinsics, detections, board, size, distortion, names,
                                f"the board is seen within {limit:.0f} degrees of square-on")  # fmt: skip
    errors = np.full(len(names), np.nan)
    errors[used] = intrinsics.view_rms
    bar = max(OUTLIER_FACTOR * np.median(intrinsics.view_rms), OUTLIER_FLOOR)
    outliers = used & (errors > bar)
    for i in np.flatnonzero(outliers):
        rejected[names[i]] = (f"corners {errors[i]:.2f} px rms off the camera, more than {OUTLIER_FACTOR:g} "
                              "times the other images' (something in front of the board?)")  # fmt: skip
    used, intrinsics = _without(outliers, used, intrinsics, detections, board, size, distortion, names,
                                "the corners agree with the others'")  # fmt: skip
    return used, tilt, rejected, intrinsics


def _without(dropped, used, intrinsics, detections, board, size, distortion, names, where):
    """The views used and their intrinsics once ``dropped`` views are left out."""
    if not dropped.any():
        return used, intrinsics
    used = used & ~dropped
    _enough(used, names, where)
    kept = [detections[i] for i in np.flatnonzero(used)]
    return used, calibrate_intrinsics(kept, board, size, distortion=distortion)


@dataclass(frozen=True)
class _Settings:
    """How the hand-eye is solved, for the result and each bootstrap resample alike."""

    method: HandEyeMethod
    distortion: DistortionModel
    refine: bool
    tcp_noise: tuple[float, float]

    def solve(self, views: list[Detection], board: Board, intrinsics: Intrinsics, poses: Array):
        """(hand-eye, refinement or None, camera) from the views' intrinsics and TCP poses."""
        hand_eye = calibrate_hand_eye(poses, intrinsics.T_board_in_camera, method=self.method)
        camera = replace(intrinsics.camera, T_camera_in_tcp=hand_eye.T_camera_in_tcp)
        if not self.refine:
            return hand_eye, None, camera
        noise = max(intrinsics.rms / np.sqrt(2.0), PIXEL_NOISE_FLOOR)  # per coordinate, the free views' error
        refined = refine_calibration(views, board, camera, poses, hand_eye.T_board_in_base, pixel_noise=noise,
                                     tcp_noise=self.tcp_noise, distortion=self.distortion)  # fmt: skip
        X = refined.camera.T_camera_in_tcp
        hand_eye = hand_eye_with_residuals(X, refined.T_board_in_base, poses, refined.T_board_in_camera,
                                           method=self.method, refined=True)  # fmt: skip
        return hand_eye, refined, refined.camera


def _with_hand_eye(result: Calibration, poses: Array, settings: _Settings, notes: list[str]) -> Calibration:
    used_poses = poses[result.used]
    spread = rotation_spread(used_poses)
    degenerate = spread[1] < MIN_ROTATION_SPREAD
    advice = (
        f"the robot poses turn {np.degrees(spread[0]):.1f} degrees (RMS) about one axis but only "
        f"{np.degrees(spread[1]):.2f} about any other: rotations about parallel axes leave the "
        "hand-eye undetermined; turn the wrist about a second axis "
        f"(> {np.degrees(MIN_ROTATION_SPREAD):.0f} degrees)"
    )
    if spread[1] < REFUSED_ROTATION_SPREAD:
        raise CalibrationError(f"calibration: {advice}")
    views = [result.detections[i] for i in np.flatnonzero(result.used)]
    try:
        hand_eye, refined, camera = settings.solve(views, result.board, result.intrinsics, used_poses)
    except CalibrationError as error:
        if degenerate:
            raise CalibrationError(f"calibration: {advice}") from None
        raise error from None
    if degenerate:
        notes.append(advice)
    if refined is not None:
        notes.extend(_refinement_notes(refined))
    return replace(result, camera=camera, T_tcp_in_base=poses, hand_eye=hand_eye, refinement=refined,
                   rotation_spread=spread)  # fmt: skip


def _refinement_notes(refined: Refinement) -> list[str]:
    """What the user should know about a refinement: not converged, poses that disagree."""
    notes = []
    if not refined.converged:
        notes.append(f"the refinement stopped after {refined.evaluations} evaluations before it converged")
    position, rotation = refined.tcp_correction
    if np.any(refined.tcp_correction > TCP_DISAGREEMENT * np.asarray(refined.tcp_noise)):
        notes.append(
            f"the views move the TCP poses by {position * 1e3:.2f} mm and {np.degrees(rotation):.3f} degrees "
            f"RMS per axis, more than {TCP_DISAGREEMENT:g} times the noise given "
            f"({refined.tcp_noise[0] * 1e3:g} mm, {np.degrees(refined.tcp_noise[1]):g} degrees): give the "
            "robot's accuracy (--tcp-noise), or check that each pose is its image's"
        )
    return notes


def _refinement_report(refined: Refinement) -> dict[str, Any]:
    """The refinement's part of the report: where it started, where it ended, how it weighed."""
    initial, final = refined.initial, refined.camera
    change = initial.T_camera_in_tcp[:3, :3].T @ final.T_camera_in_tcp[:3, :3]
    moved = final.T_camera_in_tcp[:3, 3] - initial.T_camera_in_tcp[:3, 3]
    correction_mm, correction_deg = (
        float(refined.tcp_correction[0] * 1e3),
        float(np.degrees(refined.tcp_correction[1])),
    )
    return {
        "rms_px_before": refined.rms_initial,
        "rms_px": refined.rms,
        "intrinsics_before": {k: getattr(initial, k) for k in ("fx", "fy", "cx", "cy")},
        "intrinsics": {k: getattr(final, k) for k in ("fx", "fy", "cx", "cy")},
        "distortion_before": None if initial.distortion is None else initial.distortion.tolist(),
        "T_camera_in_tcp_before": initial.T_camera_in_tcp.tolist(),
        "T_board_in_base_before": refined.T_board_in_base_initial.tolist(),
        "hand_eye_change_deg": float(np.degrees(Rotation.from_matrix(change).magnitude())),
        "hand_eye_change_mm": float(np.linalg.norm(moved) * 1e3),
        "pixel_noise_px": refined.pixel_noise,
        "tcp_noise": {"mm": refined.tcp_noise[0] * 1e3, "deg": float(np.degrees(refined.tcp_noise[1]))},
        "tcp_correction_rms": {"mm": correction_mm, "deg": correction_deg},
        "converged": refined.converged,
        "evaluations": refined.evaluations,
    }


def _bootstrap(result: Calibration, settings: _Settings, n: int, seed: int):
    rng = np.random.default_rng(seed)
    views = [result.detections[i] for i in np.flatnonzero(result.used)]
    poses = None if result.T_tcp_in_base is None else result.T_tcp_in_base[result.used]
    size = (result.camera.width, result.camera.height)
    intrinsics, rotations, translations = [], [], []
    for _ in range(n):
        pick = np.sort(rng.integers(0, len(views), len(views)))
        if len(np.unique(pick)) < max(MIN_VIEWS, MIN_POSES):
            continue
        try:
            picked = [views[i] for i in pick]
            sample = calibrate_intrinsics(picked, result.board, size, distortion=settings.distortion)
            camera = sample.camera
            if poses is not None:
                camera = settings.solve(picked, result.board, sample, poses[pick])[2]
                X = camera.T_camera_in_tcp
        except CalibrationError:
            continue
        intrinsics.append(_intrinsic_vector(camera))
        if poses is not None:
            error = X[:3, :3] @ result.camera.T_camera_in_tcp[:3, :3].T
            rotations.append(Rotation.from_matrix(error).as_rotvec())
            translations.append(X[:3, 3])
    spread = (
        dict(zip(result.intrinsics.std, np.std(intrinsics, axis=0).tolist(), strict=True))
        if intrinsics
        else {}
    )
    if poses is None or not rotations:
        return Uncertainty(len(intrinsics), spread)
    return Uncertainty(len(intrinsics), spread, np.std(rotations, axis=0), np.std(translations, axis=0))


def _intrinsic_vector(camera: PinholeCamera) -> Array:
    distortion = np.zeros(0) if camera.distortion is None else camera.distortion
    return np.concatenate([[camera.fx, camera.fy, camera.cx, camera.cy], distortion])


def _names(names: Sequence[str] | None, n: int) -> tuple[str, ...]:
    if n == 0:
        msg = "calibration: no images"
        raise CalibrationError(msg)
    if names is None:
        return tuple(f"image {i}" for i in range(n))
    if len(names) != n:
        msg = f"calibration: {n} images but {len(names)} names"
        raise CalibrationError(msg)
    return tuple(names)


def _image_size(images: Sequence[ArrayLike], names: tuple[str, ...]) -> tuple[int, int]:
    shapes = [np.shape(image)[:2] for image in images]
    for name, shape in zip(names, shapes, strict=True):
        if shape != shapes[0]:
            msg = (f"calibration: {name}: image of {shape[1]}x{shape[0]} px, expected "
                   f"{shapes[0][1]}x{shapes[0][0]} as {names[0]}")  # fmt: skip
            raise CalibrationError(msg)
    return int(shapes[0][1]), int(shapes[0][0])


def _checked_poses(T_tcp_in_base: ArrayLike | None, n: int) -> Array | None:
    if T_tcp_in_base is None:
        return None
    poses = np.asarray(T_tcp_in_base, dtype=np.float64)
    if poses.ndim != 3 or len(poses) != n:
        count = len(poses) if poses.ndim == 3 else f"an array of shape {poses.shape} for"
        msg = f"calibration: {n} images but {count} TCP poses; expected one (4, 4) pose per image"
        raise CalibrationError(msg)
    try:
        return check_poses(poses, name="calibration: TCP poses")
    except ValueError as error:
        raise CalibrationError(str(error)) from None


def _checked_noise(tcp_noise: Any) -> tuple[float, float]:
    values = np.asarray(tcp_noise, dtype=np.float64) if np.ndim(tcp_noise) == 1 else np.zeros(0)
    if values.shape != (2,) or not np.all(np.isfinite(values) & (values > 0.0)):
        msg = f"calibration: TCP noise: expected two positive numbers ([m], [rad]), got {tcp_noise!r}"
        raise CalibrationError(msg)
    return float(values[0]), float(values[1])


def _enough(mask: NDArray[np.bool_], names: tuple[str, ...], where: str) -> None:
    if mask.sum() < MIN_VIEWS:
        msg = (f"calibration: {where} in only {mask.sum()} of the {len(names)} images; expected at "
               f"least {MIN_VIEWS}")  # fmt: skip
        raise CalibrationError(msg)
