"""What a `source` names, and the reconnection backoff."""

from __future__ import annotations

import pytest

from physpose.camera import Backoff, CameraError, CaptureSettings, SourceKind, parse_source


@pytest.mark.parametrize(
    ("text", "kind", "target"),
    [
        ("0", SourceKind.DEVICE, "/dev/video0"),
        ("12", SourceKind.DEVICE, "/dev/video12"),
        ("/dev/video2", SourceKind.DEVICE, "/dev/video2"),
        ("clip.avi", SourceKind.FILE, "clip.avi"),
        ("file:///data/clip.mp4", SourceKind.FILE, "/data/clip.mp4"),
        ("rtsp://10.0.0.5:554/stream1", SourceKind.STREAM, "rtsp://10.0.0.5:554/stream1"),
        ("http://cam.local/video.mjpg", SourceKind.STREAM, "http://cam.local/video.mjpg"),
    ],
)
def test_sources_are_told_apart(text: str, kind: SourceKind, target: str) -> None:
    spec = parse_source(text)
    assert (spec.kind, spec.target) == (kind, target)
    assert spec.live is (kind is not SourceKind.FILE)
    assert spec.index == (int(text) if text.isdigit() else None)


def test_backoff_doubles_up_to_the_cap_and_resets() -> None:
    backoff = Backoff(0.5, 3.0)
    assert [backoff.next_delay() for _ in range(5)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    backoff.reset()
    assert backoff.next_delay() == 0.5
    with pytest.raises(ValueError, match="initial_s <= max_s"):
        Backoff(2.0, 1.0)


def test_capture_settings_and_conversions_refuse_bad_values() -> None:
    with pytest.raises(CameraError, match="both be 0 or both positive"):
        CaptureSettings(width=640)
    with pytest.raises(CameraError, match="timeout_s must be positive"):
        CaptureSettings(timeout_s=0)
