"""The ChArUco board: its geometry in millimetres, the OpenCV board object, and its ideal image.

A ChArUco board is a chessboard whose white squares hold ArUco markers: the markers identify each
corner, so a partly visible or tilted board still gives labelled corners (a plain chessboard must be
seen whole). Every calibration step takes the same `BoardSpec`, which is all a printout is known by.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from physpose.calibration.errors import CalibrationError

__all__ = ["DICTIONARIES", "BoardSpec", "Rect", "board_rectangles"]

DICTIONARIES = {name: getattr(cv2.aruco, name) for name in dir(cv2.aruco) if name.startswith("DICT_")}


@dataclass(frozen=True)
class BoardSpec:
    """`squares_x` columns by `squares_y` rows of `square_mm` squares, markers of `marker_mm`.

    The default fits an A4 or US-letter page with margins (175 x 245 mm).
    """

    squares_x: int = 5
    squares_y: int = 7
    square_mm: float = 35.0
    marker_mm: float = 26.0
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.squares_x < 2 or self.squares_y < 2:
            raise CalibrationError(f"a board needs at least 2x2 squares, not {self.squares_x}x{self.squares_y}")
        if not 0 < self.marker_mm < self.square_mm:
            raise CalibrationError(
                f"markers ({self.marker_mm} mm) must be smaller than the squares ({self.square_mm} mm)"
            )
        if self.dictionary not in DICTIONARIES:
            raise CalibrationError(f"unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_5X5_100, DICT_6X6_250)")
        markers = (self.squares_x * self.squares_y) // 2
        capacity = int(cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary]).bytesList.shape[0])
        if markers > capacity:
            raise CalibrationError(f"{self.dictionary} has {capacity} markers; the board needs {markers}")

    @classmethod
    def parse_squares(cls, text: str) -> tuple[int, int]:
        """`7x5` as (columns, rows)."""
        try:
            cols, rows = (int(v) for v in text.lower().split("x"))
        except ValueError as err:
            raise CalibrationError(f"board size {text!r} must look like 5x7 (columns x rows)") from err
        return cols, rows

    @property
    def width_mm(self) -> float:
        return self.squares_x * self.square_mm

    @property
    def height_mm(self) -> float:
        return self.squares_y * self.square_mm

    @property
    def corner_count(self) -> int:
        """Inner chessboard corners: the points a view can contribute."""
        return (self.squares_x - 1) * (self.squares_y - 1)

    @cached_property
    def board(self) -> Any:
        """The cv2.aruco.CharucoBoard (lengths in metres, so poses come out in metres)."""
        dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_mm / 1000.0, self.marker_mm / 1000.0, dictionary
        )

    def corner_points(self) -> npt.NDArray[np.float64]:
        """(N, 3) board-frame positions of the inner corners in metres, indexed by ChArUco corner id.

        Board frame (OpenCV's): origin at the outer top-left corner, x along the columns, y down the
        rows, z into the board.
        """
        return np.asarray(self.board.getChessboardCorners(), dtype=np.float64).reshape(-1, 3)

    def image(self, pixels_per_square: int, border_squares: float = 0.0) -> npt.NDArray[np.uint8]:
        """The ideal board as a mono8 image, each square exactly `pixels_per_square` pixels wide.

        Drawn from the board's geometry (`board_rectangles`), the same rectangles the PDF
        holds; OpenCV's own `generateImage` asserts on some sizes (80 or 150 pixels a square, say).
        A white `border_squares` margin (the quiet zone marker detection needs) surrounds it.
        """
        if pixels_per_square < 8:
            raise CalibrationError("pixels_per_square must be at least 8 for the markers to be drawn")
        scale = pixels_per_square / self.square_mm
        img = np.full((self.squares_y * pixels_per_square, self.squares_x * pixels_per_square), 255, np.uint8)
        for r in board_rectangles(self):
            x0, x1 = round(r.x * scale), round((r.x + r.w) * scale)
            y0, y1 = round(r.y * scale), round((r.y + r.h) * scale)
            img[y0:y1, x0:x1] = 0
        pad = round(border_squares * pixels_per_square)
        if pad:
            return np.asarray(cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255), np.uint8)
        return img


@dataclass(frozen=True)
class Rect:
    """A black rectangle in board millimetres (origin at the board's top-left, y down)."""

    x: float
    y: float
    w: float
    h: float


def board_rectangles(spec: BoardSpec) -> list[Rect]:
    """The board as black rectangles: the chessboard squares, then each marker's cells row by row."""
    board = spec.board
    corners = [np.asarray(c, dtype=np.float64).reshape(4, 3)[:, :2] * 1000.0 for c in board.getObjPoints()]
    ids = np.asarray(board.getIds()).reshape(-1)
    with_marker = {(int(c[:, 0].mean() // spec.square_mm), int(c[:, 1].mean() // spec.square_mm)) for c in corners}
    rects = [
        Rect(col * spec.square_mm, row * spec.square_mm, spec.square_mm, spec.square_mm)
        for row in range(spec.squares_y)
        for col in range(spec.squares_x)
        if (col, row) not in with_marker
    ]
    dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARIES[spec.dictionary])
    cells = int(dictionary.markerSize) + 2  # one cell of black border on each side
    for marker_id, quad in zip(ids, corners, strict=True):
        bits = cv2.aruco.generateImageMarker(dictionary, int(marker_id), cells, borderBits=1)
        x0, y0 = quad[0]
        cell = (quad[1, 0] - quad[0, 0]) / cells
        for r in range(cells):
            c = 0
            while c < cells:  # merge runs of black cells in a row into one rectangle
                if bits[r, c] >= 128:
                    c += 1
                    continue
                start = c
                while c < cells and bits[r, c] < 128:
                    c += 1
                rects.append(Rect(x0 + start * cell, y0 + r * cell, (c - start) * cell, cell))
    return rects
