"""Where the package's data folders (msgs/, launch/, models/, calibration/) are.

From a source checkout or editable install they sit beside the `physpose` package; a wheel install
puts them under `<prefix>/share/physpose` (what `$(find-pkg-share physpose)` resolves to). A folder that
is not there is a ResourceNotFound (a PhysposeError, and a FileNotFoundError for callers that catch that).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

from physpose.errors import ResourceNotFound

__all__ = [
    "DETECTOR_CARD",
    "DETECTOR_SCORE",
    "FAR_LANDMARKS_CARD",
    "NEAR_PEOPLE",
    "data_dir",
    "package_path",
    "sha256_file",
    "share_dir",
]

# The main launch's person detector (a card under the share folder) and its score threshold, chosen by
# recall, IDF1 and MOTA on real footage (models/movenet/README.md): what launch/physpose.launch.yaml's
# keypoints node names (a test keeps the two equal), and the default of every command that measures or
# calibrates people "as the main launch does" (eval tracking, eval keypoints, calibrate ground --people,
# benchmarks/people.py).
DETECTOR_CARD = "models/movenet/movenet.yaml"
DETECTOR_SCORE = 0.3
# ... and the lighter landmark model it gives the people after the NEAR_PEOPLE tallest (models/blazepose/README.md)
FAR_LANDMARKS_CARD = "models/blazepose/pose_landmark_lite.yaml"
NEAR_PEOPLE = 3


def share_dir() -> Path:
    """The package's share directory: the folder that holds package.xml."""
    source = Path(__file__).resolve().parent.parent
    if (source / "package.xml").is_file():
        return source
    installed = Path(sys.prefix) / "share" / "physpose"
    if (installed / "package.xml").is_file():
        return installed
    raise ResourceNotFound(f"physpose share directory not found (looked in {source} and {installed})")


def package_path(path: str | os.PathLike[str]) -> Path:
    """A data path as a user gives it: relative to the working folder when it is there; else, when it is in
    the share directory (`models/motion_k50`, as the READMEs write them), that one; else as given (so that
    the error names what the user wrote)."""
    given = Path(path).expanduser()
    if given.is_absolute() or given.exists():
        return given
    packaged = share_dir() / given
    return packaged if packaged.exists() else given


def data_dir(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The shared data sets: an explicit path, else $PHYSPOSE_DATA, else ../shared/data of the checkout."""
    if explicit is not None:
        path = Path(explicit)
    elif os.environ.get("PHYSPOSE_DATA"):
        path = Path(os.environ["PHYSPOSE_DATA"])
    else:
        path = share_dir().parent / "shared" / "data"
    if not path.is_dir():
        raise ResourceNotFound(f"data directory {path} does not exist (pass --data DIR or set PHYSPOSE_DATA)")
    return path


def sha256_file(path: str | os.PathLike[str]) -> str:
    """The hex sha256 of a file's bytes, read in 1 MiB pieces: what model cards record of their files."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()
