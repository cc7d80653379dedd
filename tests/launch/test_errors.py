"""Malformed launch files: each error names its file, line and key, and all come before anything starts."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import write

from physpose.launch import LaunchError, parse_launch_file

# (case id, launch file, line, key, message): the one diagnostic each file must give.
CASES = [
    (
        "unknown-key",
        """
        launch:
          - node:
              exec: talker
              respwn: true
        """,
        4,
        "node.respwn",
        "unknown key; did you mean 'respawn'? (allowed: pkg, exec,",
    ),
    (
        "missing-argument",
        """
        launch:
          - arg: {name: rate, default: "5"}
          - arg:
              name: camera
              description: which camera
          - node: {exec: talker, name: $(var camera)}
        """,
        4,
        "arg.name",
        "missing argument 'camera': it has no default; pass camera:=VALUE",
    ),
    (
        "wrong-type-bool",
        """
        launch:
          - node:
              exec: talker
              respawn: sometimes
        """,
        4,
        "node.respawn",
        "wrong type: expected a boolean (true or false), got 'sometimes'",
    ),
    (
        "wrong-type-seconds",
        """
        launch:
          - node:
              exec: talker
              respawn: true
              respawn_delay: -1
        """,
        5,
        "node.respawn_delay",
        "wrong type: expected a number of seconds >= 0, got number -1",
    ),
    (
        "wrong-type-yaml-boolean-name",
        """
        launch:
          - node:
              exec: talker
              name: yes
        """,
        4,
        "node.name",
        "wrong type: expected a string, got boolean true",
    ),
    (
        "unknown-node",
        """
        launch:
          - node:
              pkg: physpose
              exec: talkr
        """,
        4,
        "node.exec",
        "unknown node physpose/talkr (available: listener, relay, talker); did you mean 'talker'?",
    ),
    (
        "unknown-package",
        """
        launch:
          - node: {pkg: nav2_bringup, exec: talker}
        """,
        2,
        "node.pkg",
        "unknown package 'nav2_bringup' (packages with nodes: physpose)",
    ),
    (
        "unknown-parameter",
        """
        launch:
          - node:
              exec: talker
              param:
                - name: rate
                  value: 10.0
        """,
        5,
        "node.param[0].name",
        "unknown parameter of physpose/talker; did you mean 'rate_hz'?",
    ),
    (
        "wrong-parameter-type",
        """
        launch:
          - node:
              exec: listener
              param:
                - {name: report_s, value: soon}
        """,
        5,
        "node.param[0].value",
        "wrong type: physpose/listener parameter report_s is float, got 'soon'",
    ),
    (
        "undefined-variable",
        """
        launch:
          - arg: {name: ns, default: robot}
          - node:
              exec: talker
              namespace: $(var namespace)
        """,
        5,
        "node.namespace",
        "$(var namespace): no argument or let named 'namespace' (defined: ns)",
    ),
    (
        "eval-refused",
        """
        launch:
          - let:
              name: x
              value: $(eval __import__('os').system('true'))
        """,
        4,
        "let.value",
        "$(eval ...) would run Python from the launch file; a launch file is data",
    ),
    (
        "unknown-action",
        """
        launch:
          - node: {exec: talker}
          - executable: {cmd: rm -rf /tmp/x}
        """,
        3,
        "executable",
        "unknown action: a launch file starts registered nodes only (node/container)",
    ),
    (
        "invalid-yaml",
        """
        launch:
          - node: {exec: talker
          - node: {exec: listener}
        """,
        3,
        None,
        "invalid YAML",
    ),
    (
        "duplicate-key",
        """
        launch:
          - node:
              exec: talker
              name: a
              name: b
        """,
        5,
        "name",
        "duplicate key (first given on line 4)",
    ),
    (
        "python-tag",
        """
        launch:
          - node:
              exec: !!python/object/apply:os.system ["true"]
        """,
        3,
        None,
        "invalid YAML: could not determine a constructor for the tag 'tag:yaml.org,2002:python/object/apply:os.system'",
    ),
    (
        "bad-node-name",
        """
        launch:
          - node: {exec: talker, name: 2cams}
        """,
        2,
        "node.name",
        "node name '2cams' must be letters, digits and '_' and not start with a digit",
    ),
    (
        "bad-remap",
        """
        launch:
          - node:
              exec: talker
              remap:
                - {from: image, to: "camera//image"}
        """,
        5,
        "node.remap[0]",
        "topic name 'camera//image' must not contain '//' or end with '/'",
    ),
    (
        "if-and-unless",
        """
        launch:
          - node: {exec: talker, if: "true", unless: "false"}
        """,
        2,
        "node.unless",
        "'if' and 'unless' cannot both be given",
    ),
    (
        "container-node",
        """
        launch:
          - container:
              name: box
              composable_node:
                - {exec: relay}
                - {exec: listner}
        """,
        6,
        "container.composable_node[1].exec",
        "unknown node physpose/listner",
    ),
    (
        "not-a-launch-file",
        """
        - node: {exec: talker}
        """,
        1,
        "launch",
        "a launch file is a mapping with a top-level 'launch:' list",
    ),
    (
        "misindented-action",
        """
        launch:
          - node:
            exec: talker
        """,
        2,
        "launch[0]",
        "an action is a mapping with one key (arg, let, node, container, group, include, "
        "push_ros_namespace), got keys node, exec (indent the keys under 'node:')",
    ),
    (
        "missing-exec",
        """
        launch:
          - node:
              name: cam
        """,
        3,
        "node.exec",
        "missing key 'exec'",
    ),
    (
        "checked-when-switched-off",
        """
        launch:
          - group:
              if: "false"
              children:
                - node: {exec: talker, outptu: screen}
        """,
        5,
        "node.outptu",
        "unknown key; did you mean 'output'?",
    ),
    (
        "unsupported-ros-key",
        """
        launch:
          - node:
              exec: talker
              launch-prefix: gdb -ex run --args
        """,
        4,
        "node.launch-prefix",
        "unknown key: a launch file is data; it cannot wrap a node in another program",
    ),
    (
        "params-file-missing",
        """
        launch:
          - node:
              exec: talker
              param:
                - from: nowhere.yaml
        """,
        5,
        "node.param[0].from",
        "no such parameter file:",
    ),
    (
        "include-not-yaml",
        """
        launch:
          - include:
              file: other_launch.py
        """,
        3,
        "include.file",
        "only YAML launch files can be included (a launch file is data): other_launch.py",
    ),
]


@pytest.mark.parametrize(("text", "line", "key", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_each_malformed_file_gives_its_precise_error(
    tmp_path: Path, text: str, line: int, key: str | None, message: str
) -> None:
    path = write(tmp_path, "bad.launch.yaml", text)
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    err = caught.value
    assert len(err.diagnostics) == 1, str(err)
    prefix = f"{path}:{line}: " + (f"{key}: " if key else "")

    # the list of available nodes grows with the project: compare everything around it
    def unlisted(text: str) -> str:
        return re.sub(r"\(available: [^)]*\)", "(available: ...)", text)

    assert unlisted(str(err)).startswith(unlisted(prefix + message)), str(err)
    assert (err.file, err.line, err.key) == (str(path), line, key)


def test_every_error_is_reported_at_once(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "bad.launch.yaml",
        """
        launch:
          - node:
              exec: talkr
          - node:
              exec: listener
              output: loud
              respawn_max_retries: many
          - wat: {}
        """,
    )
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert [(d.line, d.key) for d in caught.value.diagnostics] == [
        (3, "node.exec"),
        (6, "node.output"),
        (7, "node.respawn_max_retries"),
        (8, "wat"),
    ]


def test_errors_inside_an_included_file_name_that_file(tmp_path: Path) -> None:
    inner = write(tmp_path, "inner.launch.yaml", "launch:\n  - arg: {name: x}\n  - node: {exec: talker, nme: a}\n")
    path = write(
        tmp_path,
        "outer.launch.yaml",
        """
        launch:
          - include:
              file: inner.launch.yaml
              arg:
                - {name: x, value: "1"}
                - {name: y, value: "2"}
        """,
    )
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert [str(d) for d in caught.value.diagnostics] == [
        f"{inner}:3: node.nme: unknown key; did you mean 'name'? (allowed: pkg, exec, name, namespace, "
        "param, remap, env, output, respawn, respawn_delay, respawn_delay_max, respawn_burst, "
        "respawn_interval, respawn_max_retries, required, on_exit, sigterm_timeout, if, unless)",
        f"{path}:6: include.arg.name: inner.launch.yaml declares no argument 'y' (it declares: x)",
    ]


def test_include_cycles_are_refused(tmp_path: Path) -> None:
    write(tmp_path, "a.launch.yaml", "launch:\n  - include: {file: b.launch.yaml}\n")
    write(tmp_path, "b.launch.yaml", "launch:\n  - include: {file: a.launch.yaml}\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(tmp_path / "a.launch.yaml")
    assert caught.value.line == 2 and caught.value.key == "include.file"
    assert "include cycle" in caught.value.message


def test_unknown_command_line_arguments_are_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "a.launch.yaml", "launch:\n  - arg: {name: rate, default: '1'}\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path, {"rtae": "5"})
    assert str(caught.value) == f"{path}: rtae: unknown argument 'rtae' given on the command line (declared: rate)"


def test_duplicate_node_names_are_refused(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - node: {exec: talker, name: cam}
          - container:
              name: box
              composable_node:
                - {exec: relay, name: cam}
        """,
    )
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert (
        str(caught.value) == f"{path}:6: container.composable_node[0].name: node /cam is already launched at {path}:2"
    )


def test_parameter_files_are_checked_against_the_node(tmp_path: Path) -> None:
    write(tmp_path, "params.yaml", "/lab/cam:\n  ros__parameters:\n    rate_hz: fast\n    widht: 3\n")
    path = write(
        tmp_path,
        "a.launch.yaml",
        """
        launch:
          - node:
              exec: talker
              name: cam
              namespace: lab
              param: [{from: params.yaml}]
        """,
    )
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    params = tmp_path / "params.yaml"
    assert [str(d) for d in caught.value.diagnostics] == [
        f"{path}:6: node.param[0].from: rate_hz in {params}: wrong type: physpose/talker parameter rate_hz is "
        "float, got 'fast'",
        f"{path}:6: node.param[0].from: widht in {params}: unknown parameter of physpose/talker; did you mean "
        "'width'? (it has: best_effort, diagnostics_s, frame_id, height, rate_hz, use_sim_time, width)",
    ]
    write(tmp_path, "params.yaml", "other:\n  ros__parameters:\n    rate_hz: fast\n")
    resolved = parse_launch_file(path)  # the file has no section for this node: nothing to check
    assert resolved.processes[0].nodes[0].params_files == (str(params.resolve()),)
    write(tmp_path, "params.yaml", "cam: {ros__parameters: {x: " + "[" * 1000 + "]" * 1000 + "}}\n")
    with pytest.raises(LaunchError, match=r"unreadable parameter file: .*nested more than 64 levels deep"):
        parse_launch_file(path)
