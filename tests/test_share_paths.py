"""Every data path a launch file or a node default names resolves through the share folder, from any working
folder; setup.py ships every file of the share folders (every model folder, every file a card names)."""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import subprocess
from pathlib import Path
from types import ModuleType

import pytest
import yaml

from physpose.resources import package_path, share_dir

ROOT = Path(__file__).resolve().parent.parent
DATA_FOLDERS = ("models", "calibration", "recordings", "msgs", "launch")


def setup_module_of_checkout() -> ModuleType:
    spec = importlib.util.spec_from_file_location("physpose_setup", ROOT / "setup.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # setup() itself runs only as __main__
    return module


def shipped() -> dict[str, str]:
    """Installed path under share/physpose -> source path, as setup.py lists them."""
    out: dict[str, str] = {}
    for folder, files in setup_module_of_checkout().data_files():
        for source in files:
            out[f"{folder}/{Path(source).name}".removeprefix("share/physpose/")] = source
    return out


def test_launch_files_name_no_data_path_relative_to_the_working_folder() -> None:
    relative = re.compile(r"^(\./)?(" + "|".join(DATA_FOLDERS) + r")/")
    found = []
    for path in sorted((ROOT / "launch").glob("*.launch.yaml")):
        stack = [yaml.safe_load(path.read_text())]
        while stack:
            item = stack.pop()
            if isinstance(item, dict):
                stack += [v for k, v in item.items() if k != "description"]
            elif isinstance(item, list):
                stack += item
            elif isinstance(item, str) and relative.match(item):
                found.append(f"{path.name}: {item}")
    assert found == []


def test_the_main_launch_names_its_pose_model_through_the_share_folder() -> None:
    text = (ROOT / "launch" / "physpose.launch.yaml").read_text()
    assert "$(find-pkg-share physpose)/models/blazepose/pose_landmark_full.yaml" in text


def test_readme_style_model_names_resolve_from_any_working_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from physpose.nodes.keypoints import resolve_model

    monkeypatch.chdir(tmp_path)
    card = share_dir() / "models" / "blazepose" / "pose_landmark_full.yaml"
    assert resolve_model("models/blazepose/pose_landmark_full.yaml") == card
    assert resolve_model("blazepose/pose_landmark_full.yaml") == card
    assert package_path("models/motion_k50") == share_dir() / "models" / "motion_k50"
    # a relative path the user's folder holds means that one
    (tmp_path / "models" / "motion_k50").mkdir(parents=True)
    assert package_path("models/motion_k50") == Path("models/motion_k50")
    assert package_path("models/nothing_here") == Path("models/nothing_here")  # the error names what was given


def git(*args: str) -> list[str]:
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        pytest.skip("needs the git checkout")
    done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=False)
    assert done.returncode in (0, 1), done.stderr  # check-ignore: 1 when nothing is ignored
    return done.stdout.splitlines()


def test_setup_py_ships_every_tracked_file_of_the_share_folders_and_nothing_ignored() -> None:
    files = shipped()
    tracked = {f for f in git("ls-files", "--", *DATA_FOLDERS) if not Path(f).name.startswith(".")}  # .gitignore
    assert tracked and tracked <= set(files.values()), sorted(tracked - set(files.values()))
    assert git("check-ignore", "--no-index", *files.values()) == []  # no checkpoint, no local cache
    assert all(installed == source for installed, source in files.items() if source != "package.xml")
    folders = {p.name for p in (ROOT / "models").iterdir() if p.is_dir()}
    assert {"motion", "motion_k50", "blazepose", "egopose", "simpoe", "agentformer", "humanoid"} <= folders
    for folder in folders:
        assert any(k.startswith(f"models/{folder}/") for k in files), folder


def card_files(folder: Path) -> set[str]:
    """The files a model folder's cards name."""
    names: set[str] = set()
    for card in folder.glob("*.yaml"):
        data = yaml.safe_load(card.read_text())
        names.add(data["model"])
        if (data.get("decoder") or {}).get("detector"):
            names.add(data["decoder"]["detector"])
    for card in folder.glob("*.json"):
        data = json.loads(card.read_text())
        if not isinstance(data, dict):
            continue
        names |= set((data.get("files") or {}).values())
        if isinstance(data.get("database"), str):
            names.add(data["database"])
        if isinstance(data.get("sha256"), str) and (folder / f"{card.stem}.onnx").exists():
            names.add(f"{card.stem}.onnx")  # an AgentFormer fold's card: <fold>.json beside <fold>.onnx
    return names


def test_every_file_a_card_names_ships() -> None:
    files = shipped()
    for folder in sorted(p for p in (ROOT / "models").iterdir() if p.is_dir()):
        named = card_files(folder)
        if folder.name != "humanoid":
            assert named, folder.name
        for name in named:
            assert f"models/{folder.name}/{name}" in files, (folder.name, name)
