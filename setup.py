"""The data files only: pyproject.toml holds the package's metadata.

Everything under the share folders installs to `<prefix>/share/physpose/...` (what
`physpose.resources.share_dir()` and `$(find-pkg-share physpose)` find in a wheel install), found by
walking the folders, so a new model folder ships without editing a list.
"""

from __future__ import annotations

from pathlib import Path

from setuptools import setup

ROOT = Path(__file__).resolve().parent
SHARE = "share/physpose"
FOLDERS = ("calibration", "launch", "models", "msgs", "recordings")


def left_out(relative: Path) -> bool:
    """What stays local (as in .gitignore): dotfiles, caches, PyTorch checkpoints, recordings/*.npz."""
    parts = relative.parts
    return (
        any(p.startswith(".") or p == "__pycache__" for p in parts)
        or relative.suffix in (".pt", ".pyc")
        or (parts[0] == "recordings" and relative.suffix == ".npz")
    )


def data_files(root: Path = ROOT) -> list[tuple[str, list[str]]]:
    """(install folder, [source files relative to `root`]) for package.xml and every file of FOLDERS."""
    found: dict[str, list[str]] = {SHARE: ["package.xml"]}
    for folder in FOLDERS:
        for path in sorted((root / folder).rglob("*")):
            relative = path.relative_to(root)
            if path.is_file() and not left_out(relative):
                found.setdefault(f"{SHARE}/{relative.parent.as_posix()}", []).append(relative.as_posix())
    return sorted(found.items())


if __name__ == "__main__":
    setup(data_files=data_files())
