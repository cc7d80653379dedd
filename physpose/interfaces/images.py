"""Images between sensor_msgs and arrays, the cv_bridge of physpose: the one table of encodings.

`image_from_array` / `array_from_image` wrap a raw sensor_msgs/Image without copying; `to_cv` gives any
Image or CompressedImage in the encoding a consumer wants (OpenCV's BGR, mono8, or as sent); `from_cv`
turns an OpenCV frame into an encoding; `compress` / `decompress` make and read CompressedImage with
ROS image_transport's format strings (`"<raw encoding>; jpeg compressed bgr8"`), so rqt, rviz and
`republish` decode what physpose sends.

Why not rosbags-image (`rosbags.image.message_to_cvimage`), measured with 0.10.4: it ignores `step`, so
a row-padded Image decodes silently into wrong pixels; an undecodable CompressedImage ends in a bare
AssertionError (and in None under `python -O`); a mono JPEG asked for as bgr8 comes back 2-D. Those are
the inputs a streaming node has to survive, so the conversion is written here, once, with one error type.

OpenCV is imported on first use, so a process that only moves messages never loads it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

import physpose.interfaces.messages as messages
from physpose.interfaces.convert import header
from physpose.interfaces.typestore import InterfaceError

__all__ = [
    "ENCODINGS",
    "Encoding",
    "array_from_image",
    "compress",
    "decompress",
    "fill_image",
    "from_cv",
    "image_from_array",
    "to_cv",
]


@dataclass(frozen=True)
class Encoding:
    """A sensor_msgs/Image encoding: element type, channels, and channel order ("" for data, not colour)."""

    dtype: str
    channels: int
    order: str  # "bgr", "rgb", "bgra", "rgba", "grey", or "" (depth, flow, ...)


ENCODINGS: dict[str, Encoding] = {
    "rgb8": Encoding("u1", 3, "rgb"),
    "bgr8": Encoding("u1", 3, "bgr"),
    "rgba8": Encoding("u1", 4, "rgba"),
    "bgra8": Encoding("u1", 4, "bgra"),
    "mono8": Encoding("u1", 1, "grey"),
    "mono16": Encoding("<u2", 1, "grey"),
    "16UC1": Encoding("<u2", 1, "grey"),
    "32FC1": Encoding("<f4", 1, "grey"),
    "32FC2": Encoding("<f4", 2, ""),
}
# what from_cv / to_cv convert into (8-bit colour or grey)
CV_ENCODINGS = ("bgr8", "rgb8", "mono8")

Image = npt.NDArray[np.uint8]


def _encoding(name: str) -> Encoding:
    try:
        return ENCODINGS[name]
    except KeyError:
        raise InterfaceError(f"unsupported image encoding {name!r} (one of {', '.join(ENCODINGS)})") from None


def image_from_array(array: npt.NDArray[Any], encoding: str, stamp_ns: int, frame_id: str = "") -> Any:
    """sensor_msgs/Image whose data is a flat view of `array` (no copy when it is contiguous)."""
    enc = _encoding(encoding)
    if array.ndim not in (2, 3) or (array.shape[2] if array.ndim == 3 else 1) != enc.channels:
        raise InterfaceError(f"array of shape {array.shape} does not fit encoding {encoding}")
    array = np.ascontiguousarray(array, dtype=np.dtype(enc.dtype))
    height, width = array.shape[:2]
    return messages.Image(
        header=header(stamp_ns, frame_id),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * enc.channels * array.itemsize,
        data=array.reshape(-1).view(np.uint8),
    )


def fill_image(msg: Any, array: npt.NDArray[Any], encoding: str, stamp_ns: int, frame_id: str = "") -> None:
    """Sets a sensor_msgs/Image whose `data` is already `array.nbytes` long (a loaned message) to `array`: its
    pixels are copied into `data` in place, the other fields set as image_from_array sets them."""
    enc = _encoding(encoding)
    if array.ndim not in (2, 3) or (array.shape[2] if array.ndim == 3 else 1) != enc.channels:
        raise InterfaceError(f"array of shape {array.shape} does not fit encoding {encoding}")
    array = np.asarray(array, dtype=np.dtype(enc.dtype))
    if len(msg.data) != array.nbytes:
        raise InterfaceError(f"the message's data has {len(msg.data)} bytes, the image {array.nbytes}")
    height, width = array.shape[:2]
    np.copyto(
        msg.data.reshape(array.shape[:2] + array.shape[2:] if array.itemsize == 1 else (-1,)),
        array if array.itemsize == 1 else array.reshape(-1).view(np.uint8),
    )
    msg.header = header(stamp_ns, frame_id)
    msg.height, msg.width, msg.encoding, msg.is_bigendian = height, width, encoding, 0
    msg.step = width * enc.channels * array.itemsize


def array_from_image(image: Any) -> npt.NDArray[Any]:
    """A (height, width[, channels]) view of a sensor_msgs/Image's data; checks sizes, step and encoding."""
    enc = _encoding(image.encoding)
    itemsize = np.dtype(enc.dtype).itemsize
    row = image.width * enc.channels * itemsize
    if image.height == 0 or image.width == 0:
        raise InterfaceError(f"empty image ({image.width}x{image.height})")
    if image.step < row or len(image.data) < image.step * image.height:
        raise InterfaceError(
            f"image data of {len(image.data)} bytes is too short for {image.width}x{image.height} "
            f"{image.encoding} with step {image.step}"
        )
    data = np.asarray(image.data, dtype=np.uint8)[: image.step * image.height]
    rows = data.reshape(image.height, image.step)[:, :row]
    out = rows.view(np.dtype(enc.dtype).newbyteorder(">" if image.is_bigendian else "<"))
    shape = (image.height, image.width) if enc.channels == 1 else (image.height, image.width, enc.channels)
    return out.reshape(shape)


def _grey8(array: npt.NDArray[Any], encoding: str) -> Image:
    """8-bit grey of a grey image: 16-bit keeps its high byte, 32FC1 is intensity in [0, 1] (finite)."""
    if encoding == "32FC1":
        if not np.isfinite(array).all():
            bad = int(np.count_nonzero(~np.isfinite(array)))
            raise InterfaceError(f"32FC1 image has {bad} non-finite pixels")
        grey: Image = np.clip(array * 255.0 + 0.5, 0, 255).astype(np.uint8)
        return grey
    if array.dtype != np.uint8:
        return (array.astype(np.uint16) >> 8).astype(np.uint8)
    return np.asarray(array, dtype=np.uint8)


@functools.cache
def _conversion_codes() -> dict[tuple[str, str], int]:
    """(channel order, target order) -> the cv2.cvtColor code; built once, on first use (imports cv2)."""
    import cv2

    return {
        ("grey", "bgr"): cv2.COLOR_GRAY2BGR,
        ("grey", "rgb"): cv2.COLOR_GRAY2RGB,
        ("bgr", "rgb"): cv2.COLOR_BGR2RGB,
        ("bgr", "grey"): cv2.COLOR_BGR2GRAY,
        ("rgb", "bgr"): cv2.COLOR_RGB2BGR,
        ("rgb", "grey"): cv2.COLOR_RGB2GRAY,
        ("bgra", "bgr"): cv2.COLOR_BGRA2BGR,
        ("bgra", "rgb"): cv2.COLOR_BGRA2RGB,
        ("bgra", "grey"): cv2.COLOR_BGRA2GRAY,
        ("rgba", "bgr"): cv2.COLOR_RGBA2BGR,
        ("rgba", "rgb"): cv2.COLOR_RGBA2RGB,
        ("rgba", "grey"): cv2.COLOR_RGBA2GRAY,
    }


def _convert(array: npt.NDArray[Any], order: str, wanted: str) -> Image:
    """An 8-bit array of channel `order` ("bgr", "rgb", "bgra", "rgba", "grey") in encoding `wanted`."""
    import cv2

    target = {"bgr8": "bgr", "rgb8": "rgb", "mono8": "grey"}[wanted]
    if order == target:
        return np.ascontiguousarray(array, dtype=np.uint8)
    code = _conversion_codes()[(order, target)]
    return np.ascontiguousarray(cv2.cvtColor(np.ascontiguousarray(array), code), dtype=np.uint8)


def _cv_order(frame: npt.NDArray[Any]) -> str:
    channels = 1 if frame.ndim == 2 else frame.shape[2]
    if channels not in (1, 3, 4):
        raise InterfaceError(f"frame of shape {frame.shape}: 1, 3 or 4 channels expected")
    return {1: "grey", 3: "bgr", 4: "bgra"}[channels]


def from_cv(frame: Image, encoding: str) -> Image:
    """An OpenCV frame (BGR, BGRA or grey, 8-bit) in `encoding` (bgr8, rgb8 or mono8)."""
    if frame is None or frame.size == 0:
        raise InterfaceError("empty frame")
    if frame.dtype != np.uint8:
        raise InterfaceError(f"frame of dtype {frame.dtype}; 8-bit frames expected")
    if encoding not in CV_ENCODINGS:
        raise InterfaceError(f"unsupported output encoding {encoding!r} (one of {', '.join(CV_ENCODINGS)})")
    order = _cv_order(frame)
    if order == "grey":
        frame = frame.reshape(frame.shape[:2])
    return _convert(frame, order, encoding)


def to_cv(msg: Any, encoding: str = "bgr8") -> npt.NDArray[Any]:
    """A sensor_msgs/Image or CompressedImage as an array in `encoding`: bgr8 (OpenCV's order), rgb8,
    mono8 (grey images of 16 bits keep their high byte, 32FC1 is intensity in [0, 1]), or "passthrough"
    (the raw view, no conversion). InterfaceError for anything that does not decode."""
    if hasattr(msg, "format"):  # CompressedImage
        return decompress(msg, "" if encoding == "passthrough" else encoding)[0]
    if encoding == "passthrough":
        return array_from_image(msg)
    if encoding not in CV_ENCODINGS:
        raise InterfaceError(f"cannot convert images to {encoding!r} (one of {', '.join(CV_ENCODINGS)}, passthrough)")
    array = array_from_image(msg)
    enc = ENCODINGS[msg.encoding]
    if not enc.order:
        raise InterfaceError(f"{msg.encoding} images are data, not pictures; read them with encoding='passthrough'")
    if enc.order == "grey":
        array = _grey8(array, msg.encoding)
    return _convert(array, enc.order, encoding)


def compress(image: Image, encoding: str, stamp_ns: int, frame_id: str, *, fmt: str = "jpeg", quality: int = 90) -> Any:
    """sensor_msgs/CompressedImage of an 8-bit image in `encoding` (JPEG quality 1-100, or PNG)."""
    import cv2

    if fmt not in ("jpeg", "png"):
        raise InterfaceError(f"unsupported compression {fmt!r} (jpeg or png)")
    enc = ENCODINGS.get(encoding)
    if enc is None or enc.dtype != "u1" or not enc.order:
        raise InterfaceError(f"cannot compress {encoding} images (8-bit colour or mono only)")
    mono = enc.order == "grey"
    bgr = image if mono else _convert(image, enc.order, "bgr8")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, data = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", bgr, params)
    if not ok:
        raise InterfaceError(f"{fmt} encoding of a {image.shape} image failed")
    return messages.CompressedImage(
        header=header(stamp_ns, frame_id),
        format=f"{encoding}; {fmt} compressed {'mono8' if mono else 'bgr8'}",
        data=data.reshape(-1),
    )


def decompress(msg: Any, encoding: str = "") -> tuple[Image, str]:
    """(image, encoding) of a sensor_msgs/CompressedImage: `encoding` "" gives the sender's raw encoding
    when the format string names one (else bgr8 / mono8 as decoded)."""
    import cv2

    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if data.size == 0:
        raise InterfaceError("compressed image with no data")
    fmt = str(msg.format)
    original, _, rest = fmt.partition(";")
    original = original.strip() if rest else ""
    decoded = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if decoded is None:
        raise InterfaceError(f"cannot decode {data.size} bytes of compressed image (format {fmt!r})")
    if decoded.dtype != np.uint8:
        raise InterfaceError(f"decoded a {decoded.dtype} image; only 8-bit images are supported")
    wanted = encoding or (original if original in CV_ENCODINGS else "")
    if not wanted:
        wanted = "mono8" if decoded.ndim == 2 else "bgr8"
    return from_cv(np.asarray(decoded, dtype=np.uint8), wanted), wanted
