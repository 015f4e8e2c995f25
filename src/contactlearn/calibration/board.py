"""Calibration boards (checkerboard, ChArUco) and finding their corners in an image with OpenCV.

The board frame is OpenCV's: x along the board's columns, y along its rows, z into the board (a
camera in front of it sees it at z > 0); its origin is the first inner corner of a checkerboard,
the outer corner of a ChArUco board. A board is counted in squares, ``columns x rows``, for both
kinds (a checkerboard of 10 x 7 squares has 9 x 6 inner corners).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..camera import import_cv2
from ..errors import CalibrationError

BoardKind = Literal["checkerboard", "charuco"]

#: The fewest corners a view must show: a homography has 8 degrees of freedom (4 points), and a
#: ChArUco view of fewer than 6 non-collinear corners is too weak to place the board.
MIN_CORNERS = 6


@dataclass(frozen=True)
class Detection:
    """The board's corners found in one image.

    Attributes
    ----------
    pixels : (M, 2) [px] corner positions in the image
    ids : (M,) int, which of the board's corners (rows of :attr:`Board.corners`) they are
    """

    pixels: NDArray[np.float64]
    ids: NDArray[np.intp]


@dataclass(frozen=True)
class Board:
    """A calibration board.

    Parameters
    ----------
    kind : "checkerboard" or "charuco"
    columns, rows : int, squares across and down (>= 4 each)
    square : float [m], side of a square
    marker : float [m], side of a ChArUco marker (smaller than ``square``); None for a checkerboard
    dictionary : str, the ArUco dictionary of a ChArUco board (OpenCV's name, e.g. "DICT_5X5_100")
    legacy : bool, a ChArUco board drawn by OpenCV before 4.6 (its markers start one square later
        when the row count is even)
    """

    kind: BoardKind
    columns: int
    rows: int
    square: float
    marker: float | None = None
    dictionary: str = "DICT_5X5_100"
    legacy: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("checkerboard", "charuco"):
            msg = f"board: expected kind 'checkerboard' or 'charuco', got {self.kind!r}"
            raise CalibrationError(msg)
        if min(self.columns, self.rows) < 4:
            msg = f"board: expected at least 4 x 4 squares, got {self.columns} x {self.rows}"
            raise CalibrationError(msg)
        if not 0.0 < self.square < np.inf:
            msg = f"board: expected a positive square size [m], got {self.square!r}"
            raise CalibrationError(msg)
        if self.kind == "charuco" and not (self.marker is not None and 0.0 < self.marker < self.square):
            msg = f"board: expected a ChArUco marker [m] smaller than its square, got {self.marker!r}"
            raise CalibrationError(msg)

    def __str__(self) -> str:
        size = f"{self.columns}x{self.rows} squares of {self.square * 1e3:g} mm"
        if self.kind == "charuco":
            return f"ChArUco board of {size} ({self.marker * 1e3:g} mm {self.dictionary} markers)"
        return f"checkerboard of {size}"

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner corners across and down."""
        return self.columns - 1, self.rows - 1

    @property
    def corners(self) -> NDArray[np.float64]:
        """(M, 3) the inner corners in the board frame [m], row by row (OpenCV's order)."""
        across, down = self.pattern_size
        j, i = np.divmod(np.arange(across * down), across)
        first = 1.0 if self.kind == "charuco" else 0.0
        return np.column_stack([(i + first) * self.square, (j + first) * self.square, np.zeros(len(i))])

    @property
    def symmetric(self) -> bool:
        """Whether a checkerboard looks the same turned by 180° (both counts even or both odd):
        then its corners may be numbered from either end, and its frame can flip between views."""
        return self.kind == "checkerboard" and (self.columns + self.rows) % 2 == 0

    def check_numbering(self) -> None:
        """Raise unless the board numbers its corners the same from every side (for a hand-eye)."""
        if self.symmetric:
            msg = (f"board: a {self} looks the same turned by 180 degrees, so its corners can be "
                   "numbered from either end and the hand-eye fails; use one with an even and an odd "
                   "count of squares (e.g. 10x7) or a ChArUco board")  # fmt: skip
            raise CalibrationError(msg)

    def detect(self, image: ArrayLike) -> Detection | None:
        """Find the board's corners in an image, to sub-pixel accuracy.

        Parameters
        ----------
        image : (H, W) grey or (H, W, 3) RGB, uint8

        Returns
        -------
        Detection, or None when the board (at least :data:`MIN_CORNERS` corners of it, not all
        on one line) is not in the image.
        """
        cv2 = import_cv2("finding a calibration board")
        grey = _grey(cv2, np.asarray(image))
        if self.kind == "checkerboard":
            flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
            found, pixels = cv2.findChessboardCornersSB(grey, self.pattern_size, flags=flags)
            if not found:
                return None
            return Detection(self._refined(cv2, grey, pixels.reshape(-1, 2)), np.arange(len(self.corners)))
        board, markers = self.opencv_board(), cv2.aruco.DetectorParameters()
        markers.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX  # a better first guess
        detector = cv2.aruco.CharucoDetector(board, cv2.aruco.CharucoParameters(), markers)
        pixels, ids, _, _ = detector.detectBoard(grey)
        if ids is None or len(ids) < MIN_CORNERS or board.checkCharucoCornersCollinear(ids):
            return None
        return Detection(pixels.reshape(-1, 2).astype(np.float64), ids.ravel().astype(np.intp))

    def _refined(self, cv2: Any, grey: NDArray[np.uint8], pixels: NDArray) -> NDArray[np.float64]:
        """Checkerboard corners refined by ``cv2.cornerSubPix`` in a window of 0.3 of the squares'
        size in the image (2 to 10 px half-width): the saddle of the four squares around each.

        (``findChessboardCornersSB``'s own refinement, ``CALIB_CB_ACCURACY``, leaves a bias on
        rendered, tilted boards that shows as a focal length 0.25 % too long.)
        """
        across, down = self.pattern_size
        grid = pixels.reshape(down, across, 2)
        steps = [np.linalg.norm(np.diff(grid, axis=axis), axis=-1).ravel() for axis in (0, 1)]
        half = int(np.clip(round(0.3 * np.median(np.concatenate(steps))), 2, 10))
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
        corners = np.ascontiguousarray(pixels, dtype=np.float32).reshape(-1, 1, 2)
        return (
            cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), criteria)
            .reshape(-1, 2)
            .astype(np.float64)
        )

    def opencv_board(self) -> Any:
        """The ``cv2.aruco.CharucoBoard`` of a ChArUco board."""
        cv2 = import_cv2("a ChArUco board")
        name = getattr(cv2.aruco, self.dictionary, None)
        if not self.dictionary.startswith("DICT_") or not isinstance(name, int):
            msg = f"board: unknown ArUco dictionary {self.dictionary!r} (expected e.g. DICT_5X5_100)"
            raise CalibrationError(msg)
        dictionary = cv2.aruco.getPredefinedDictionary(name)
        needed = self.columns * self.rows // 2
        if needed > len(dictionary.bytesList):
            msg = (f"board: {self.dictionary} has {len(dictionary.bytesList)} markers, a board of "
                   f"{self.columns}x{self.rows} squares needs {needed}")  # fmt: skip
            raise CalibrationError(msg)
        board = cv2.aruco.CharucoBoard((self.columns, self.rows), self.square, self.marker, dictionary)
        board.setLegacyPattern(self.legacy)
        return board

    def image(self, pixels_per_square: int, *, margin: int = 1) -> NDArray[np.uint8]:
        """(H, W) uint8 picture of the board, ``margin`` squares of white around it, its corners
        numbered by :meth:`detect` from the top left (a checkerboard's first square is white)."""
        px = pixels_per_square
        size = ((self.columns + 2 * margin) * px, (self.rows + 2 * margin) * px)
        if self.kind == "charuco":
            return self.opencv_board().generateImage(size, marginSize=margin * px, borderBits=1)
        i, j = np.meshgrid(np.arange(size[0]) // px - margin, np.arange(size[1]) // px - margin)
        on_board = (i >= 0) & (i < self.columns) & (j >= 0) & (j < self.rows)
        return np.where(on_board & ((i + j) % 2 == 1), 0, 255).astype(np.uint8)


def _grey(cv2: Any, image: NDArray) -> NDArray[np.uint8]:
    if image.ndim == 3 and image.shape[2] in (3, 4):
        image = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)
    if image.ndim != 2 or image.dtype != np.uint8:
        msg = f"board: expected an 8-bit grey (H, W) or RGB (H, W, 3) image, got {image.dtype} {image.shape}"
        raise CalibrationError(msg)
    return image
