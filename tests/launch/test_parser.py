"""Launch files resolve to the graph ROS 2 launch semantics give: args, lets, groups, includes, params."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import write

from physpose.launch import LaunchError, Respawn, parse_cli_arguments, parse_launch_file
from physpose.launch.model import format_param_value
from physpose.node import NodeSpec as RuntimeNodeSpec
from physpose.node.parameters import parse_assignment
from physpose.resources import share_dir


def test_arguments_defaults_overrides_and_lets(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - arg: {name: rate, default: "15.0", description: frames per second}
          - arg: {name: who}
          - let: {name: label, value: "cam_$(var who)"}
          - node:
              exec: talker
              name: $(var label)
              param:
                - {name: rate_hz, value: $(var rate)}
        """,
    )
    desc = parse_launch_file(path, {"who": "left"})
    (proc,) = desc.processes
    node = proc.nodes[0]
    assert node.name == "cam_left"
    assert node.parameters == {"rate_hz": 15.0}
    assert desc.configurations == {"who": "left", "rate": "15.0", "label": "cam_left"}
    assert [(a.name, a.default, a.description) for a in desc.arguments] == [
        ("rate", "15.0", "frames per second"),
        ("who", None, ""),
    ]
    assert parse_launch_file(path, {"who": "x", "rate": "60"}).processes[0].nodes[0].parameters == {"rate_hz": 60}


def test_env_and_find_pkg_share_substitutions(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - node:
              exec: listener
              name: $(env LISTENER_NAME fallback)
              param:
                - {name: topic, value: "$(optenv NOT_SET_ANYWHERE)img"}
              env:
                - {name: SHARE, value: $(find-pkg-share physpose)}
                - {name: HERE, value: $(dirname)}
        """,
    )
    proc = parse_launch_file(path, environ={}).processes[0]
    assert proc.nodes[0].name == "fallback"
    assert proc.nodes[0].parameters == {"topic": "img"}
    assert proc.env == {"SHARE": str(share_dir()), "HERE": str(tmp_path)}
    assert parse_launch_file(path, environ={"LISTENER_NAME": "ears"}).processes[0].nodes[0].name == "ears"


def test_groups_push_namespaces_and_scope_lets(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - let: {name: n, value: outer}
          - group:
              - push_ros_namespace: {namespace: robot}
              - let: {name: n, value: inner}
              - node: {exec: talker, name: "$(var n)_a"}
              - group:
                  namespace: arm
                  children:
                    - node: {exec: talker, name: b}
                    - node: {exec: talker, name: c, namespace: wrist}
                    - node: {exec: talker, name: d, namespace: /absolute}
          - node: {exec: talker, name: "$(var n)_e"}
          - group:
              scoped: false
              children:
                - let: {name: n, value: leaked}
          - node: {exec: talker, name: "$(var n)_f"}
        """,
    )
    names = [p.nodes[0].fully_qualified_name for p in parse_launch_file(path).processes]
    assert names == [
        "/robot/inner_a",
        "/robot/arm/b",
        "/robot/arm/wrist/c",
        "/absolute/d",
        "/outer_e",
        "/leaked_f",
    ]


def test_group_forwarding_false_keeps_only_what_is_listed(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - let: {name: a, value: one}
          - let: {name: b, value: two}
          - group:
              forwarding: false
              keep:
                - {name: b, value: $(var b)}
              children:
                - node: {exec: talker, name: "x_$(var b)"}
                - node: {exec: talker, name: "y_$(var a)"}
        """,
    )
    with pytest.raises(LaunchError) as err:
        parse_launch_file(path)
    assert err.value.line == 10 and err.value.key == "node.name"
    assert "no argument or let named 'a'" in err.value.message


def test_include_with_arguments_namespaces_and_scoping(tmp_path: Path) -> None:
    write(
        tmp_path,
        "parts/camera.launch.yaml",
        """
        launch:
          - arg: {name: cam, default: front}
          - arg: {name: rate, default: "10.0"}
          - let: {name: private, value: x}
          - node:
              exec: talker
              name: $(var cam)
              param: [{name: rate_hz, value: $(var rate)}]
        """,
    )
    path = write(
        tmp_path,
        "top.launch.yaml",
        """
        launch:
          - arg: {name: rate, default: "30.0"}
          - include:
              file: parts/camera.launch.yaml
          - group:
              - push_ros_namespace: {namespace: rear}
              - include:
                  file: $(dirname)/parts/camera.launch.yaml
                  arg:
                    - {name: cam, value: back}
          - node: {exec: listener, name: "l_$(var rate)_done", if: "false"}
          - node: {exec: listener, name: ears}
        """,
    )
    desc = parse_launch_file(path)
    got = [(p.nodes[0].fully_qualified_name, p.nodes[0].parameters) for p in desc.processes]
    # The includer's `rate` reaches the included file (ROS 2 forwards configurations to includes).
    assert got == [
        ("/front", {"rate_hz": 30.0}),
        ("/rear/back", {"rate_hz": 30.0}),
        ("/ears", {}),
    ]
    assert "private" not in desc.configurations  # an include's lets stay in it
    assert desc.processes[0].location is not None
    assert desc.processes[0].location.file == str(tmp_path / "parts/camera.launch.yaml")


def test_conditions_on_nodes_groups_includes_and_composable_nodes(tmp_path: Path) -> None:
    write(tmp_path, "inc.launch.yaml", "launch:\n  - node: {exec: talker, name: included}\n")
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - arg: {name: sim, default: "true"}
          - node: {exec: talker, name: a, if: $(var sim)}
          - node: {exec: talker, name: b, unless: $(var sim)}
          - group:
              if: "0"
              children:
                - node: {exec: talker, name: c}
          - include: {file: inc.launch.yaml, unless: "False"}
          - container:
              name: box
              composable_node:
                - {exec: relay, name: r1, if: "TRUE"}
                - {exec: relay, name: r2, if: "false"}
        """,
    )
    procs = parse_launch_file(path).processes
    assert [p.label for p in procs] == ["a", "included", "box"]
    assert [n.name for n in procs[2].nodes] == ["r1"]
    assert [p.label for p in parse_launch_file(path, {"sim": "false"}).processes] == ["b", "included", "box"]


def test_parameter_types_follow_ros2_rules(tmp_path: Path) -> None:
    params = write(tmp_path, "talker.params.yaml", "/**:\n  ros__parameters:\n    width: 64\n")
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - let: {name: h, value: "48"}
          - node:
              exec: talker
              param:
                - {name: rate_hz, value: 5}
                - {name: height, value: $(var h)}
                - {name: frame_id, value: "'007'"}
                - from: talker.params.yaml
          - node:
              exec: listener
              param:
                - {name: topic, value: "'true'"}
                - {name: report_s, value: "1"}
        """,
    )
    talker, listener = parse_launch_file(path).processes
    assert talker.nodes[0].parameters == {"rate_hz": 5, "height": 48, "frame_id": "007"}
    assert talker.nodes[0].params_files == (str(params.resolve()),)
    # strings are read as YAML, as ROS 2 does: "1" is an int (fine for a float), "'true'" a string
    assert listener.nodes[0].parameters == {"topic": "true", "report_s": 1}


def test_nested_params_and_lists_without_node_checks(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - node:
              exec: talker
              param:
                - name: group
                  param:
                    - {name: ints, value: [1, 2, 3]}
                    - {name: mixed, value: [1, 2.5]}
                    - {name: strings, value: ["2", "a, b"]}
                    - name: deeper
                      param:
                        - {name: flag, value: true}
                - {name: yaml_list, value: "[1, 2]"}
                - {name: empty, value: ""}
        """,
    )
    params = parse_launch_file(path, check_nodes=False).processes[0].nodes[0].parameters
    assert params == {
        "group.ints": [1, 2, 3],
        "group.mixed": [1.0, 2.5],
        "group.strings": ["2", "a, b"],
        "group.deeper.flag": True,
        "yaml_list": [1, 2],
        "empty": "",
    }


@pytest.mark.parametrize(
    "value",
    [
        True,
        0,
        -3,
        2.5,
        1e-05,
        1e100,
        float("inf"),
        "plain",
        "true",
        "007",
        "a: b",
        "it's",
        "",
        " pad",
        "two\nlines",
        "tab\there",
        "ünïcode",
        "x: [1",
        [1, 2],
        [0.5, 1.0],
        ["x", "y, z", "true"],
        [True, False],
        ["a\nb", "it's"],
    ],
)
def test_param_values_reach_the_node_with_their_type(value: object) -> None:
    """`-p key:=value` as the launch writes it reads back (as YAML, in `physpose run`) to the same value."""
    _, parsed = parse_assignment(f"k:={format_param_value(value)}")  # type: ignore[arg-type]
    assert parsed == value and type(parsed) is type(value)


def test_remaps_process_options_and_container_specs(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - node:
              exec: talker
              name: cam
              remap: [{from: image, to: /camera/image}]
              respawn: "true"
              respawn_delay: 0.5
              respawn_delay_max: 4
              respawn_burst: 7
              respawn_interval: "30"
              respawn_max_retries: 3
              output: both
              sigterm_timeout: 2
          - container:
              name: box
              on_exit: shutdown
              composable_node:
                - exec: relay
                  name: relay
                  namespace: pipe
                  remap: [{from: image, to: /camera/image}]
                  param: [{name: scale, value: 4}]
                - {pkg: physpose, exec: listener}
        """,
    )
    cam, box = parse_launch_file(path).processes
    assert cam.nodes[0].remappings == ("image:=/camera/image",)
    assert (cam.respawn, cam.output, cam.sigterm_timeout) == (
        Respawn(delay=0.5, delay_max=4.0, burst=7, interval=30.0, max_retries=3),
        "both",
        2.0,
    )
    assert cam.respawn is not None
    assert [cam.respawn.delay_for(n) for n in (1, 2, 3, 4, 5)] == [0.5, 1.0, 2.0, 4.0, 4.0]  # doubling, capped
    assert box.kind == "container" and box.required and box.respawn is None
    spec = json.loads(json.dumps(box.container_spec()))
    assert spec[0] == {
        "exec": "relay",
        "pkg": "physpose",
        "name": "relay",
        "namespace": "/pipe",
        "parameters": {"scale": 4},
        "remappings": ["image:=/camera/image"],
        "params_files": [],
    }
    assert [RuntimeNodeSpec.from_dict(d).exec for d in spec] == ["relay", "listener"]  # the runtime reads it
    argv = cam.argv()
    assert argv[1:4] == ["-m", "physpose", "run"]
    assert argv[4:] == ["talker", "--name", "cam", "--namespace", "/", "-r", "image:=/camera/image"]
    assert box.argv(Path("/tmp/box.json"))[3:] == ["container", "--spec", "/tmp/box.json"]


def test_nodes_of_other_packages_are_run_with_their_package(tmp_path: Path) -> None:
    path = write(tmp_path, "a.launch.yaml", "launch:\n  - node: {pkg: vision, exec: flow}\n")
    (proc,) = parse_launch_file(path, check_nodes=False).processes
    assert proc.argv()[4:] == ["flow", "--pkg", "vision", "--namespace", "/"]


def test_same_names_in_different_namespaces_get_distinct_labels(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - node: {exec: talker, name: cam, namespace: left}
          - node: {exec: talker, name: cam, namespace: right}
          - node: {exec: talker}
          - node: {exec: talker}
        """,
    )
    assert [p.label for p in parse_launch_file(path).processes] == [
        "left.cam",
        "right.cam",
        "talker",
        "talker-2",
    ]


def test_the_packaged_demo_resolves_and_describes() -> None:
    desc = parse_launch_file(share_dir() / "launch" / "demo.launch.yaml", {"rate_hz": "12"})
    assert [(p.kind, p.label) for p in desc.processes] == [("node", "camera"), ("container", "perception")]
    text = desc.describe()
    assert "physpose run talker --name camera --namespace /demo -p rate_hz:=12" in text
    assert "node /demo/listener  (physpose/listener)" in text


def test_cli_arguments() -> None:
    assert parse_cli_arguments(["a:=1", "b:=x:=y", "c:="]) == {"a": "1", "b": "x:=y", "c": ""}
    with pytest.raises(LaunchError) as err:
        parse_cli_arguments(["a=1", "ok:=1", ":=2"])
    assert [d.key for d in err.value.diagnostics] == ["a=1", ":=2"]
