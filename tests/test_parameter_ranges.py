"""Parameter descriptors with ranges: checked with the type, wherever a value comes from."""

from __future__ import annotations

from pathlib import Path

import pytest

from physpose.cli.main import main
from physpose.node import ParameterError
from physpose.node.parameters import ParameterDescriptor, coerce_parameter


def test_a_value_outside_its_range_is_refused_with_the_range() -> None:
    kappa = ParameterDescriptor("kappa", 0.0, "", low=0.0, high=1.0)
    assert coerce_parameter(kappa, 1) == 1.0 and coerce_parameter(kappa, 0.6) == 0.6
    with pytest.raises(ParameterError, match=r"kappa must be within \[0, 1\], got 1.5"):
        coerce_parameter(kappa, 1.5)
    rates = ParameterDescriptor("rates", [1.0], "", low=0.0)
    with pytest.raises(ParameterError, match=r"rates\[1\] must be within \[0, inf\]"):
        coerce_parameter(rates, [2.0, -1.0])
    assert coerce_parameter(ParameterDescriptor("free", 0.0, ""), -1e9) == -1e9  # no range: anything


def test_launch_refuses_kappa_above_one_before_any_process_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    launch = tmp_path / "ego.launch.yaml"
    launch.write_text("launch:\n  - node:\n      pkg: physpose\n      exec: ego_pose\n      name: ego_pose\n"
                      "      param:\n        - {name: kappa, value: 1.5}\n")  # fmt: skip
    assert main(["launch", str(launch), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{launch}:7:" in err and "kappa must be within [0, 1], got 1.5" in err and "bringing up" not in err
    assert main(["run", "ego_pose", "-p", "kappa:=1.5"]) == 2
    assert "kappa must be within [0, 1]" in capsys.readouterr().err
