"""Printable boards: a PNG that carries its print resolution, and a vector PDF at true scale.

Calibration is only as right as the board's known size, so the PDF draws every square and marker cell
as a rectangle in millimetres (no resampling by the printer driver) and the PNG records its pixels per
metre (pHYs chunk) so that image viewers print it at size. Either way: print at 100%, never "fit to
page", and measure the 100 mm scale bar.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np

from physpose.calibration.board import BoardSpec, Rect, board_rectangles
from physpose.calibration.errors import CalibrationError

__all__ = ["PAPER_SIZES_MM", "Rect", "board_pdf", "board_png", "board_rectangles", "write_board"]

PAPER_SIZES_MM = {"a4": (210.0, 297.0), "a3": (297.0, 420.0), "letter": (215.9, 279.4)}
_PT_PER_MM = 72.0 / 25.4


def _caption(spec: BoardSpec) -> str:
    return (
        f"ChArUco {spec.squares_x}x{spec.squares_y}, squares {spec.square_mm:g} mm, "
        f"markers {spec.marker_mm:g} mm, {spec.dictionary}. Print at 100% (no fit to page)."
    )


def _pdf_text(text: str) -> str:
    return text.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)")


def board_pdf(spec: BoardSpec, paper: str = "a4", margin_mm: float = 10.0) -> bytes:
    """A one-page vector PDF of the board at true scale, centred on `paper` (a4, a3, letter, or `fit`:
    the board plus margins). Below it: a caption and a 100 mm scale bar to check the print."""
    caption_mm = 14.0
    if paper == "fit":
        page_w, page_h = spec.width_mm + 2 * margin_mm, spec.height_mm + 2 * margin_mm + caption_mm
    elif paper in PAPER_SIZES_MM:
        page_w, page_h = PAPER_SIZES_MM[paper]

        def fits(w: float, h: float) -> bool:
            return spec.width_mm + 2 * margin_mm <= w and spec.height_mm + caption_mm + 2 * margin_mm <= h

        if not fits(page_w, page_h) and fits(page_h, page_w):
            page_w, page_h = page_h, page_w  # landscape fits where portrait does not
    else:
        raise CalibrationError(f"unknown paper {paper!r} (one of {', '.join(PAPER_SIZES_MM)}, fit)")
    if spec.width_mm + 2 * margin_mm > page_w or spec.height_mm + caption_mm + 2 * margin_mm > page_h:
        raise CalibrationError(
            f"a {spec.width_mm:g} x {spec.height_mm:g} mm board does not fit {paper} with {margin_mm:g} mm "
            "margins: use smaller squares, a larger paper, or paper 'fit'"
        )
    left = (page_w - spec.width_mm) / 2
    top = (page_h - spec.height_mm - caption_mm) / 2

    def box(x: float, y: float, w: float, h: float) -> str:  # board mm (y down) -> PDF points (y up)
        return (
            f"{(left + x) * _PT_PER_MM:.4f} {(page_h - top - y - h) * _PT_PER_MM:.4f} "
            f"{w * _PT_PER_MM:.4f} {h * _PT_PER_MM:.4f} re"
        )

    ops = ["0 g"] + [box(r.x, r.y, r.w, r.h) for r in board_rectangles(spec)] + ["f"]
    bar_y = spec.height_mm + 4.0
    bar = min(100.0, spec.width_mm)
    ops += [box(0, bar_y, bar, 1.0), "f"]
    for tick in np.arange(0.0, bar + 1e-9, 10.0):
        ops += [box(float(tick) - 0.15, bar_y - 1.5, 0.3, 2.5), "f"]
    font_pt = 7.0
    text_x = (left + bar + 4.0) * _PT_PER_MM if bar < spec.width_mm - 40 else left * _PT_PER_MM
    text_y = (page_h - top - bar_y - (1.0 if bar < spec.width_mm - 40 else 8.0)) * _PT_PER_MM
    ops += [
        "BT",
        f"/F1 {font_pt} Tf",
        f"{text_x:.3f} {text_y:.3f} Td",
        f"({_pdf_text(f'{bar:g} mm')}) Tj",
        "ET",
        "BT",
        f"/F1 {font_pt} Tf",
        f"{left * _PT_PER_MM:.3f} {(page_h - top - bar_y - 8.0) * _PT_PER_MM - font_pt:.3f} Td",
        f"({_pdf_text(_caption(spec))}) Tj",
        "ET",
    ]
    content = zlib.compress("\n".join(ops).encode("ascii"))
    w_pt, h_pt = page_w * _PT_PER_MM, page_h * _PT_PER_MM
    objects = [
        b"<< /Type /Catalog /Pages 2 0 R >>",
        b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        (
            f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {w_pt:.4f} {h_pt:.4f}] "
            "/Resources << /Font << /F1 5 0 R >> >> /Contents 4 0 R >>"
        ).encode("ascii"),
        b"<< /Length %d /Filter /FlateDecode >>\nstream\n" % len(content) + content + b"\nendstream",
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica >>",
        f"<< /Title ({_pdf_text(_caption(spec))}) /Producer (physpose) >>".encode("latin-1"),
    ]
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for number, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += b"%d 0 obj\n" % number + body + b"\nendobj\n"
    xref = len(out)
    out += b"xref\n0 %d\n0000000000 65535 f \n" % (len(objects) + 1)
    out += b"".join(b"%010d 00000 n \n" % offset for offset in offsets)
    out += b"trailer\n<< /Size %d /Root 1 0 R /Info %d 0 R >>\nstartxref\n%d\n%%%%EOF\n" % (
        len(objects) + 1,
        len(objects),
        xref,
    )
    return bytes(out)


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def board_png(spec: BoardSpec, dpi: float = 300.0, margin_mm: float = 10.0) -> bytes:
    """PNG bytes of the board with a white margin; its pHYs chunk makes one square exactly `square_mm`."""
    pixels_per_square = max(8, round(spec.square_mm / 25.4 * dpi))
    image = spec.image(pixels_per_square, border_squares=margin_mm / spec.square_mm)
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise CalibrationError("PNG encoding failed")
    data = encoded.tobytes()
    pixels_per_metre = round(pixels_per_square / (spec.square_mm / 1000.0))
    phys = _png_chunk(b"pHYs", struct.pack(">IIB", pixels_per_metre, pixels_per_metre, 1))
    ihdr_end = 8 + 8 + 13 + 4  # signature, then IHDR: length, type, 13 bytes, CRC
    return data[:ihdr_end] + phys + data[ihdr_end:]


def write_board(
    spec: BoardSpec,
    png: str | Path | None = None,
    pdf: str | Path | None = None,
    *,
    dpi: float = 300.0,
    paper: str = "a4",
    margin_mm: float = 10.0,
) -> list[Path]:
    """Writes the PNG and/or PDF; returns the paths written."""
    written = []
    for path, kind in ((png, "png"), (pdf, "pdf")):
        if path is None:
            continue
        target = Path(path)
        data = board_png(spec, dpi, margin_mm) if kind == "png" else board_pdf(spec, paper, margin_mm)
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        except OSError as err:
            raise CalibrationError(f"cannot write {target}: {err}") from err
        written.append(target)
    return written
