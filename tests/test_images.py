"""physpose.interfaces.images: the one home of image conversion, on the inputs a stream throws at it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from physpose.interfaces import (
    ENCODINGS,
    InterfaceError,
    array_from_image,
    compress,
    decompress,
    from_cv,
    image_from_array,
    msg_class,
    to_cv,
)
from physpose.interfaces.convert import header


def pattern(h: int = 24, w: int = 32) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 7 % 256, y * 11 % 256, (x + y) * 5 % 256], axis=-1).astype(np.uint8)  # BGR


def test_every_picture_encoding_converts_to_bgr_rgb_and_mono() -> None:
    bgr = pattern()
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    sources = {
        "bgr8": bgr,
        "rgb8": bgr[..., ::-1].copy(),
        "bgra8": cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA),
        "rgba8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA),
    }
    for encoding, array in sources.items():
        msg = image_from_array(array, encoding, 1, "cam")
        assert np.array_equal(to_cv(msg, "bgr8"), bgr), encoding
        assert np.array_equal(to_cv(msg, "rgb8"), bgr[..., ::-1]), encoding
        assert np.abs(to_cv(msg, "mono8").astype(int) - grey).max() <= 1, encoding
        assert to_cv(msg, "passthrough") is not None and to_cv(msg, "passthrough").shape == array.shape
    mono16 = (grey.astype(np.uint16) << 8) | 0x7F
    assert np.array_equal(to_cv(image_from_array(mono16, "mono16", 0), "mono8"), grey)
    assert np.array_equal(to_cv(image_from_array(mono16, "16UC1", 0), "bgr8")[..., 1], grey)
    ones = np.ones((4, 4), np.float32)
    assert (to_cv(image_from_array(ones, "32FC1", 0), "mono8") == 255).all()
    assert set(ENCODINGS) >= set(sources) | {"mono8", "mono16", "16UC1", "32FC1", "32FC2"}


def test_a_row_padded_image_is_read_by_its_step() -> None:
    """rosbags-image ignores `step` and returns wrong pixels; the rows here start where step says."""
    bgr = pattern(4, 5)
    padded = np.zeros((4, 16), np.uint8)
    padded[:, :15] = bgr.reshape(4, 15)
    msg = image_from_array(bgr, "bgr8", 0)
    msg.step = 16
    msg.data = padded.reshape(-1)
    assert np.array_equal(to_cv(msg, "bgr8"), bgr)
    assert np.array_equal(array_from_image(msg), bgr)


def test_bad_images_are_one_interface_error() -> None:
    bgr = pattern()
    short = image_from_array(bgr, "bgr8", 0)
    short.data = short.data[:-1]
    nan = np.ones((4, 4), np.float32)
    nan[0, 0] = np.nan
    flow = image_from_array(np.zeros((4, 4, 2), np.float32), "32FC2", 0)
    unknown = image_from_array(bgr, "bgr8", 0)
    unknown.encoding = "yuv422"
    compressed = msg_class("sensor_msgs/msg/CompressedImage")
    garbage = compressed(header=header(0), format="jpeg", data=np.arange(50, dtype=np.uint8))
    empty = compressed(header=header(0), format="jpeg", data=np.zeros(0, np.uint8))
    cases = [
        (lambda: to_cv(short), "too short"),
        (lambda: to_cv(image_from_array(nan, "32FC1", 0), "mono8"), "1 non-finite pixels"),
        (lambda: to_cv(flow, "bgr8"), "data, not pictures"),
        (lambda: to_cv(unknown), "unsupported image encoding 'yuv422'"),
        (lambda: to_cv(garbage), "cannot decode 50 bytes"),
        (lambda: to_cv(empty), "no data"),
        (lambda: to_cv(image_from_array(bgr, "bgr8", 0), "hsv"), "cannot convert images to 'hsv'"),
        (lambda: from_cv(np.zeros((0, 0, 3), np.uint8), "bgr8"), "empty frame"),
        (lambda: from_cv(np.zeros((4, 4, 3), np.float32), "bgr8"), "8-bit frames expected"),  # type: ignore[arg-type]
        (lambda: from_cv(bgr, "yuv422"), "unsupported output encoding"),
        (lambda: compress(np.zeros((4, 4), np.uint16), "16UC1", 0, ""), "cannot compress 16UC1"),  # type: ignore[arg-type]
    ]
    for call, message in cases:
        with pytest.raises(InterfaceError, match=message):
            call()


def test_compress_and_decompress_follow_image_transports_format_strings() -> None:
    rgb = pattern()[..., ::-1].copy()
    msg = compress(rgb, "rgb8", 123, "cam", quality=95)
    assert msg.format == "rgb8; jpeg compressed bgr8" and msg.header.frame_id == "cam"
    back, encoding = decompress(msg)
    assert encoding == "rgb8" and back.shape == rgb.shape
    assert np.abs(back.astype(int) - rgb).mean() < 3.0
    mono_msg = compress(rgb[..., 0].copy(), "mono8", 0, "", fmt="png")
    mono, enc = decompress(mono_msg)
    assert enc == "mono8" and np.array_equal(mono, rgb[..., 0]), "PNG is lossless"
    assert decompress(msg, "mono8")[0].ndim == 2
    # a mono JPEG asked for as BGR is BGR (rosbags-image returns it 2-D)
    assert to_cv(mono_msg, "bgr8").shape == rgb.shape
    assert np.array_equal(to_cv(mono_msg, "passthrough"), rgb[..., 0])
