"""Parameter descriptors with ranges: checked with the type, wherever a value comes from."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from physpose.cli.main import main
from physpose.node import ParameterError, available_nodes, load_node_class, params_of
from physpose.node.parameters import ParameterDescriptor, coerce_parameter, describe_parameters, param

NODES = sorted(exe for pkg, exe in available_nodes() if pkg == "physpose")


def _numeric(d: ParameterDescriptor) -> bool:
    value = d.default[0] if isinstance(d.default, list) and d.default else d.default
    return isinstance(value, int | float) and not isinstance(value, bool)


def test_a_value_outside_its_range_is_refused_with_the_range() -> None:
    kappa = ParameterDescriptor("kappa", 0.0, "", low=0.0, high=1.0)
    assert coerce_parameter(kappa, 1) == 1.0 and coerce_parameter(kappa, 0.6) == 0.6
    with pytest.raises(ParameterError, match=r"kappa must be within \[0, 1\], got 1.5"):
        coerce_parameter(kappa, 1.5)
    rates = ParameterDescriptor("rates", [1.0], "", low=0.0)
    with pytest.raises(ParameterError, match=r"rates\[1\] must be within \[0, inf\)"):
        coerce_parameter(rates, [2.0, -1.0])
    assert coerce_parameter(ParameterDescriptor("free", 0.0, ""), -1e9) == -1e9  # no range: anything


def test_open_ends_special_values_and_choices() -> None:
    @dataclass
    class Params:
        rate: float = param(1.0, "per second", above=0.0)
        kappa: float = param(0.0, "threshold", above=0.0, below=1.0, special={0.0: "the card's"})
        mode: str = param("a", "mode", choices=("a", "b"), special={"": "the sender's"})

    rate, kappa, mode = describe_parameters(Params)
    assert (rate.range_text, kappa.range_text) == ("(0, inf)", "(0, 1)")
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ParameterError, match=r"parameter rate must be within \(0, inf\), got"):
            coerce_parameter(rate, bad)
    assert coerce_parameter(kappa, 0) == 0.0 and kappa.meaning(0.0) == "the card's"  # the special value
    with pytest.raises(ParameterError, match=r"kappa must be within \(0, 1\) or 0.0 \(the card's\), got 1.0"):
        coerce_parameter(kappa, 1.0)
    assert coerce_parameter(mode, "b") == "b" and coerce_parameter(mode, "") == ""
    with pytest.raises(ParameterError, match=r"mode must be one of a, b or '' \(the sender's\), got 'c'"):
        coerce_parameter(mode, "c")
    assert kappa.constraint_text == "within (0, 1); 0.0: the card's"
    with pytest.raises(TypeError):
        param(1.0, "both", low=0.0, above=0.0)


@pytest.mark.parametrize("executable", NODES)
def test_every_numeric_parameter_has_a_range_its_default_lies_in(executable: str) -> None:
    descriptors = params_of(load_node_class("physpose", executable))
    for d in descriptors:
        assert d.description, f"{executable} {d.name} has no description"
        if _numeric(d):
            assert d.has_range, f"{executable} {d.name} ({d.type_name}) has no range"
        coerce_parameter(d, d.default)  # the default lies in the range, or is a special value with a meaning
        meaning = d.meaning(d.default)
        assert meaning is None or meaning.strip(), f"{executable} {d.name}: special value without a meaning"
        for value, _ in d.special:  # a special value lies outside the range (else it would need no meaning)
            if _numeric(d):
                with pytest.raises(ParameterError):
                    coerce_parameter(
                        ParameterDescriptor(d.name, d.default, "", d.low, d.high, d.low_open, d.high_open), value
                    )


def test_no_node_gives_zero_a_meaning_only_its_description_states() -> None:
    for executable in NODES:
        for d in params_of(load_node_class("physpose", executable)):
            assert "(0:" not in d.description and "0 =" not in d.description, (executable, d.name)


def _launch_file(tmp_path: Path, executable: str, name: str, value: object) -> Path:
    launch = tmp_path / f"{executable}.launch.yaml"
    launch.write_text(
        f"launch:\n  - node:\n      pkg: physpose\n      exec: {executable}\n      name: n\n"
        f"      param:\n        - {{name: {name}, value: {value}}}\n"
    )
    return launch


def test_launch_refuses_kappa_above_one_before_any_process_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    launch = _launch_file(tmp_path, "ego_pose", "kappa", 1.5)
    assert main(["launch", str(launch), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{launch}:7:" in err and "kappa must be within (0, 1) or 0.0 (the model card's value), got 1.5" in err
    assert "bringing up" not in err
    assert main(["run", "ego_pose", "-p", "kappa:=1.5"]) == 2
    assert "kappa must be within (0, 1)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("executable", "name", "value", "message"),
    [
        ("talker", "rate_hz", -1.0, "rate_hz must be within (0, inf), got -1.0"),
        ("keypoints", "score_threshold", 1.2, "score_threshold must be within [0, 1], got 1.2"),
        ("planner", "p_stop", -0.1, "p_stop must be within [0, 1], got -0.1"),
        ("opencv_camera", "jpeg_quality", 0, "jpeg_quality must be within [1, 100], got 0"),
        ("trajectories", "max_group", -1, "max_group must be within [1, inf) or 0 (off: one group), got -1"),
        ("player", "clock", ".inf", "clock must be within (0, inf) or 0.0 (off), got inf"),
        ("serial_bridge", "stamp_source", "gps", "stamp_source must be one of device, host, got 'gps'"),
        ("optical_flow", "method", "farnback", "method must be one of"),
    ],
)
def test_out_of_range_values_are_refused_at_launch_with_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], executable: str, name: str, value: object, message: str
) -> None:
    launch = _launch_file(tmp_path, executable, name, value)
    assert main(["launch", str(launch), "--print"]) == 2
    err = capsys.readouterr().err
    assert f"{launch}:7:" in err and message in err, err
    assert main(["run", executable, "-p", f"{name}:={value}"]) == 2
    assert message in capsys.readouterr().err
