"""One base for physpose's errors, caught once by the CLI."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import physpose
from physpose.cli.main import main
from physpose.errors import PhysposeError

# the error each package raises on bad input
PACKAGE_ERRORS = {
    "physpose.bag": "BagError",
    "physpose.bus": "BusError",
    "physpose.calibration": "CalibrationError",
    "physpose.camera": "CameraError",
    "physpose.cli": "CliError",
    "physpose.flow": "FlowError",
    "physpose.interfaces": "InterfaceError",
    "physpose.keypoints": "KeypointsError",
    "physpose.launch": "LaunchError",
    "physpose.policies": "PolicyError",
    "physpose.serial_bridge": "SerialBridgeError",
    "physpose.names": "InvalidNameError",
    "physpose.node": "ParameterError",
    "physpose.humanoid.loaders": "ClipFormatError",
    "physpose.sim.render": "RenderError",
    "physpose.trajectories": "TrajectoryError",
    "physpose.sim.generate": "SimError",
    "physpose.viewer.video": "ViewError",
}


@pytest.mark.parametrize(("module", "name"), sorted(PACKAGE_ERRORS.items()))
def test_every_package_error_is_a_physpose_error(module: str, name: str) -> None:
    assert issubclass(getattr(importlib.import_module(module), name), PhysposeError)


def test_no_package_defines_an_error_outside_the_base() -> None:
    """Every *Error class defined in physpose derives from PhysposeError (found by walking the package)."""
    outside = []
    for info in pkgutil.walk_packages(physpose.__path__, "physpose."):
        if info.name.endswith("__main__") or info.name.startswith(("physpose.training", "physpose.viewer.rerun")):
            continue  # the [train] extra / optional viewer dependencies
        module = importlib.import_module(info.name)
        for attr, value in vars(module).items():
            if (
                isinstance(value, type)
                and issubclass(value, Exception)
                and value.__module__ == info.name
                and not attr.startswith("_")
                and not issubclass(value, PhysposeError)
            ):
                outside.append(f"{info.name}.{attr}")
    assert outside == []


def test_the_cli_prints_a_package_error_as_one_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a bag at all")
    assert main(["bag", "info", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("physpose bag: error:") and "Traceback" not in err[0]
