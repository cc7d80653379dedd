"""`physpose calibrate`: print a ChArUco board, calibrate intrinsics, find the floor, try the projection.

physpose calibrate board -o board.png --pdf board.pdf
physpose calibrate intrinsics --images shots/ -o calibration/cam.yaml
physpose calibrate intrinsics --device 0 --duration 60 -o calibration/cam.yaml
physpose calibrate ground --board-image floor.png --intrinsics calibration/cam.yaml -o calibration/cam_ground.yaml
physpose calibrate ground --height 2.4 --pitch 35 -o calibration/cam_ground.yaml
physpose calibrate project --intrinsics calibration/cam.yaml --ground calibration/cam_ground.yaml --pixel 320,400
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from physpose.calibration import (
    BoardDetection,
    BoardDetector,
    BoardSpec,
    CalibrationError,
    IntrinsicsOptions,
    ViewSelector,
    calibrate_intrinsics,
    read_camera_info,
    write_board,
    write_camera_info,
)
from physpose.calibration.ground import (
    ground_from_board,
    ground_from_height_pitch,
    ground_to_pixel,
    pixel_to_ground,
    read_ground,
    write_ground,
)
from physpose.camera import CameraError, CaptureSettings, OpenCVSource, list_images, parse_source, read_image
from physpose.cli import CliError


def _board_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("board (must match the printed board)")
    default = BoardSpec()
    g.add_argument("--squares", default=f"{default.squares_x}x{default.squares_y}", help="columns x rows of squares")
    g.add_argument("--square-mm", type=float, default=default.square_mm, help="side of a square, in mm as printed")
    g.add_argument("--marker-mm", type=float, default=default.marker_mm, help="side of a marker, in mm as printed")
    g.add_argument("--dictionary", default=default.dictionary, help="ArUco dictionary (DICT_5X5_100, ...)")


def _spec(args: argparse.Namespace) -> BoardSpec:
    cols, rows = BoardSpec.parse_squares(args.squares)
    return BoardSpec(cols, rows, args.square_mm, args.marker_mm, args.dictionary)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "calibrate",
        help="ChArUco board, camera intrinsics, ground plane",
        description="Camera calibration: print a board, calibrate intrinsics (ROS camera_info YAML), "
        "and find the camera's pose over the floor.",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    p.set_defaults(func=lambda args: _usage(p))

    b = verbs.add_parser("board", help="write a printable ChArUco board (PNG, and PDF at true scale)")
    b.add_argument("-o", "--output", type=Path, required=True, help="PNG file to write")
    b.add_argument("--pdf", type=Path, help="also write a vector PDF (print at 100%%)")
    b.add_argument("--paper", default="a4", help="PDF paper: a4, a3, letter, or fit (default a4)")
    b.add_argument("--dpi", type=float, default=300.0, help="PNG resolution (default 300)")
    b.add_argument("--margin-mm", type=float, default=10.0, help="white margin around the board (default 10)")
    _board_arguments(b)
    b.set_defaults(func=_board)

    i = verbs.add_parser("intrinsics", help="calibrate a camera from views of the board")
    src = i.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", type=Path, metavar="DIR", help="a folder of photos of the board")
    src.add_argument("--video", type=Path, metavar="FILE", help="a video of the board moving")
    src.add_argument("--device", metavar="N", help="a live camera: V4L2 index, /dev/video path or stream URL")
    src.add_argument(
        "--fov",
        type=float,
        metavar="DEG",
        help="no board: a pinhole camera of this horizontal field of view (with --width, --height)",
    )
    i.add_argument("-o", "--output", type=Path, required=True, help="camera_info YAML to write")
    i.add_argument("--camera-name", default="camera", help="camera_name in the YAML")
    i.add_argument("--min-views", type=int, default=IntrinsicsOptions.min_views, help="refuse with fewer views")
    i.add_argument("--min-corners", type=int, default=IntrinsicsOptions.min_corners, help="corners a view needs")
    i.add_argument("--max-rms", type=float, default=IntrinsicsOptions.max_rms_px, help="refuse above this error (px)")
    i.add_argument("--max-views", type=int, default=40, help="video/live: most distinct views kept (default 40)")
    i.add_argument("--rational", action="store_true", help="8-coefficient rational model (wide-angle lenses)")
    i.add_argument("--duration", type=float, default=60.0, help="live: seconds to collect views (default 60)")
    i.add_argument("--width", type=int, default=0, help="live: image width to ask for (--fov: the image width)")
    i.add_argument("--height", type=int, default=0, help="live: image height to ask for (--fov: the image height)")
    _board_arguments(i)
    i.set_defaults(func=_intrinsics)

    g = verbs.add_parser("ground", help="the camera's height and tilt over the floor")
    how = g.add_mutually_exclusive_group(required=True)
    how.add_argument("--board-image", type=Path, metavar="FILE", help="a photo with the board lying on the floor")
    how.add_argument("--height", type=float, metavar="M", help="camera height above the floor in metres")
    how.add_argument(
        "--people",
        type=Path,
        metavar="VIDEO",
        help="a video of people walking on the floor: height and pitch from their feet and heads",
    )
    g.add_argument(
        "--person-height",
        type=float,
        default=1.70,
        metavar="M",
        help="with --people: the people's mean height (default 1.70 m; the camera height scales)",
    )
    g.add_argument("--frames", type=int, default=300, help="with --people: most frames read (default 300)")
    g.add_argument(
        "--intrinsics", type=Path, metavar="YAML", help="camera_info YAML (needed with --board-image and --people)"
    )
    g.add_argument("--pitch", type=float, metavar="DEG", help="degrees below the horizon (with --height)")
    g.add_argument("--roll", type=float, default=0.0, metavar="DEG", help="roll about the optical axis")
    g.add_argument("--board-height", type=float, default=0.0, metavar="M", help="board surface above the floor")
    g.add_argument(
        "--origin",
        choices=("camera", "board"),
        default="camera",
        help="ground origin: below the camera (default) or the board's corner",
    )
    g.add_argument("--camera-name", default="camera", help="camera_name in the YAML")
    g.add_argument("-o", "--output", type=Path, required=True, help="ground YAML to write")
    _board_arguments(g)
    g.set_defaults(func=_ground)

    j = verbs.add_parser("project", help="pixels to floor points in metres, or back")
    j.add_argument("--intrinsics", type=Path, required=True, metavar="YAML")
    j.add_argument("--ground", type=Path, required=True, metavar="YAML")
    j.add_argument("--pixel", action="append", default=[], metavar="U,V", help="a pixel to put on the floor")
    j.add_argument("--point", action="append", default=[], metavar="X,Y[,Z]", help="a ground point to image")
    j.set_defaults(func=_project)


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _guard(call: Any) -> Any:
    try:
        return call()
    except (CalibrationError, CameraError) as err:
        raise CliError(str(err)) from err


def _board(args: argparse.Namespace) -> int:
    spec = _guard(lambda: _spec(args))
    written = _guard(
        lambda: write_board(spec, args.output, args.pdf, dpi=args.dpi, paper=args.paper, margin_mm=args.margin_mm)
    )
    for path in written:
        print(f"wrote {path}")
    print(
        f"board {spec.squares_x}x{spec.squares_y}, squares {spec.square_mm:g} mm, markers {spec.marker_mm:g} mm, "
        f"{spec.dictionary}: print at 100% and measure a square before calibrating"
    )
    return 0


def _image_views(folder: Path, detector: BoardDetector) -> Iterator[BoardDetection]:
    for path in list_images(folder):
        try:
            image = read_image(path)
        except CameraError as err:
            print(f"skipping {err}")
            continue
        yield detector.detect(image, path.name)


def _stream_views(args: argparse.Namespace, detector: BoardDetector) -> Iterator[BoardDetection]:
    """Distinct views of a video or live camera (see ViewSelector)."""
    live = args.device is not None
    spec = parse_source(args.device if live else str(args.video))
    source = OpenCVSource(spec, CaptureSettings(width=args.width, height=args.height) if live else CaptureSettings())
    source.open()
    selector = ViewSelector(args.min_corners, max_views=args.max_views)
    deadline = time.monotonic() + args.duration
    seen = 0
    try:
        while len(selector.kept) < args.max_views and (not live or time.monotonic() < deadline):
            frame = source.read()
            if frame is None:
                break
            seen += 1
            detection = detector.detect(frame.image, f"frame {frame.index}")
            if selector.offer(detection):
                if live:
                    print(f"view {len(selector.kept)}: {detection.count} corners ({seen} frames seen)")
                yield detection
    finally:
        source.close()
    print(f"{len(selector.kept)} distinct views of {seen} frames")


def _intrinsics(args: argparse.Namespace) -> int:
    if args.fov is not None:
        from physpose.calibration.people import intrinsics_from_fov

        if args.width <= 0 or args.height <= 0:
            raise CliError("--fov needs --width and --height (the image size in pixels)")
        cal = _guard(lambda: intrinsics_from_fov(args.width, args.height, args.fov, args.camera_name))
        text = (
            f"pinhole from a {args.fov:g} degree horizontal field of view at {args.width}x{args.height}: "
            f"f = {cal.k[0, 0]:.1f} px, no distortion (not calibrated: a board does better)"
        )
        _guard(lambda: write_camera_info(cal, args.output, comment=text))
        print(text)
        print(f"wrote {args.output}")
        return 0
    spec = _guard(lambda: _spec(args))
    detector = BoardDetector(spec)
    options = IntrinsicsOptions(
        min_views=args.min_views, min_corners=args.min_corners, max_rms_px=args.max_rms, rational_model=args.rational
    )
    views = _guard(lambda: list(_image_views(args.images, detector) if args.images else _stream_views(args, detector)))
    result = _guard(lambda: calibrate_intrinsics(views, spec, args.camera_name, options))
    report = result.report()
    _guard(lambda: write_camera_info(result.calibration, args.output, comment=report))
    print(report)
    print(f"wrote {args.output}")
    return 0


def _people_ground(args: argparse.Namespace) -> Any:
    """The camera's height and pitch from the people walking in a video (physpose.calibration.people)."""
    from physpose.calibration.people import ground_from_people
    from physpose.camera.errors import CameraError
    from physpose.camera.video_file import VideoFile
    from physpose.keypoints import EstimatorConfig, KeypointEstimator, KeypointsError, OnnxModel
    from physpose.resources import DETECTOR_CARD, DETECTOR_SCORE, share_dir

    if args.intrinsics is None:
        raise CliError("--people needs --intrinsics (camera_info YAML; without a board: calibrate intrinsics --fov)")
    if not args.people.is_file():
        raise CliError(f"--people {args.people}: no such file")
    calibration = _guard(lambda: read_camera_info(args.intrinsics))
    models = share_dir() / "models"
    try:
        est = KeypointEstimator(
            OnnxModel(models / "blazepose" / "pose_landmark_full.yaml"),
            OnnxModel(share_dir() / DETECTOR_CARD),
            EstimatorConfig(detect_every=1, score_threshold=DETECTOR_SCORE),
        )
    except KeypointsError as err:
        raise CliError(str(err)) from err
    try:
        video = VideoFile(args.people)
    except CameraError as err:
        est.close()
        raise CliError(f"--people {args.people}: cannot be opened as a video") from err
    feet, heads = [], []
    try:
        for rgb in video.frames(args.frames):
            if (rgb.shape[1], rgb.shape[0]) != (calibration.width, calibration.height):
                raise CliError(
                    f"--people {args.people} is {rgb.shape[1]}x{rgb.shape[0]}, --intrinsics "
                    f"{calibration.width}x{calibration.height}"
                )
            found = est(rgb)
            for b in found.boxes:  # people seen whole: not cut by the image's top or bottom
                if b[1] > 2 and b[3] < rgb.shape[0] - 2:
                    feet.append(((b[0] + b[2]) / 2, b[3]))
                    heads.append(((b[0] + b[2]) / 2, b[1]))
    finally:
        video.close()
        est.close()
    fit = _guard(lambda: ground_from_people(calibration, feet, heads, person_height_m=args.person_height))
    print(
        f"{fit.people} people seen whole ({fit.inliers} fit within 3x the median), heads {fit.rms_px:.1f} px RMS; "
        f"assumed {args.person_height:.2f} m tall"
    )
    return fit.ground


def _ground(args: argparse.Namespace) -> int:
    if args.people is not None:
        ground = _people_ground(args)
    elif args.height is not None:
        if args.pitch is None:
            raise CliError("--height needs --pitch (degrees below the horizon)")
        ground = _guard(lambda: ground_from_height_pitch(args.height, args.pitch, args.roll))
    else:
        if args.intrinsics is None:
            raise CliError("--board-image needs --intrinsics (the camera_info YAML of this camera)")
        spec = _guard(lambda: _spec(args))
        calibration = _guard(lambda: read_camera_info(args.intrinsics))
        image = _guard(lambda: read_image(args.board_image))
        detection = _guard(lambda: BoardDetector(spec).detect(image, args.board_image.name))
        ground = _guard(
            lambda: ground_from_board(
                detection, calibration, spec, board_height_m=args.board_height, origin=args.origin
            )
        )
    yaw, pitch, roll = ground.angles_deg()
    summary = f"camera {ground.height_m:.3f} m above the floor, pitch {pitch:.2f}°, roll {roll:.2f}°"
    if ground.origin == "board":
        x, y, _ = ground.translation
        summary += f", at ({x:.3f}, {y:.3f}) m from the board's corner, yaw {yaw:.2f}°"
    if not np.isnan(ground.reprojection_error_px):
        summary += f" (board fit {ground.reprojection_error_px:.2f} px RMS)"
    _guard(lambda: write_ground(ground, args.output, args.camera_name, comment=summary))
    print(summary)
    print(f"wrote {args.output}")
    return 0


def _numbers(text: str, counts: tuple[int, ...]) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as err:
        raise CliError(f"{text!r}: expected comma-separated numbers") from err
    if len(values) not in counts:
        raise CliError(f"{text!r}: expected {' or '.join(map(str, counts))} numbers")
    return values


def _project(args: argparse.Namespace) -> int:
    if not args.pixel and not args.point:
        raise CliError("give --pixel U,V or --point X,Y[,Z]")
    calibration = _guard(lambda: read_camera_info(args.intrinsics))
    ground = _guard(lambda: read_ground(args.ground))
    for text in args.pixel:
        x, y, _ = pixel_to_ground(ground, calibration, _numbers(text, (2,)))
        print(f"pixel {text} -> " + ("above the horizon" if np.isnan(x) else f"floor ({x:.3f}, {y:.3f}) m"))
    for text in args.point:
        values = _numbers(text, (2, 3))
        u, v = ground_to_pixel(ground, calibration, values + [0.0] * (3 - len(values)))
        print(f"point {text} -> " + ("behind the camera" if np.isnan(u) else f"pixel ({u:.1f}, {v:.1f})"))
    return 0
