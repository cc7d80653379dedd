"""Launch files that are too deep, too large or that would change what code runs are refused up front.

Each limit gives one diagnostic naming the file and line, and never a RecursionError or a launch of
hundreds of processes; `--max-processes` and `--allow-loader-env` are the user's way past them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, write

from physpose.launch import DEFAULT_MAX_PROCESSES, LaunchError, declared_arguments, parse_launch_file
from physpose.launch.environment import loader_variable_reason
from physpose.launch.parser import MAX_ACTIONS, MAX_NESTING
from physpose.launch.yaml_loader import MAX_ALIAS_EXPANSION, MAX_DEPTH

TOO_DEEP = f"mappings and lists nested more than {MAX_DEPTH} levels deep (the limit)"


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "physpose", *args], capture_output=True, text=True, cwd=ROOT, timeout=120
    )


def only_error(caught: pytest.ExceptionInfo[LaunchError]) -> str:
    assert len(caught.value.diagnostics) == 1, caught.value
    return str(caught.value.diagnostics[0])


def deep_list_file(directory: Path, levels: int) -> Path:
    value = "[" * levels + "]" * levels
    text = f"launch:\n  - node: {{exec: talker, param: [{{name: x, value: {value}}}]}}\n"
    return write(directory, "deep.launch.yaml", text)


# -- nesting ---------------------------------------------------------------------------------------


def test_yaml_nested_a_thousand_deep_is_one_error_at_its_line(tmp_path: Path) -> None:
    path = deep_list_file(tmp_path, 1000)
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert only_error(caught) == f"{path}:2: {TOO_DEEP}"


def test_yaml_at_the_depth_limit_is_read(tmp_path: Path) -> None:
    # launch mapping, action list, action mapping, node mapping, param list, param mapping: 6 levels
    path = deep_list_file(tmp_path, MAX_DEPTH - 6)
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert only_error(caught) == (  # read to the end: the innermost list is no parameter value
        f"{path}:2: node.param[0].value: wrong type: list items must all be booleans, all numbers or all strings"
    )
    path = deep_list_file(tmp_path, MAX_DEPTH - 5)
    with pytest.raises(LaunchError, match="nested more than"):
        parse_launch_file(path)


def test_block_style_groups_nested_deeply(tmp_path: Path) -> None:
    lines = ["launch:"] + [f"{'  ' * (2 * i + 1)}- group:" for i in range(300)]
    path = write(tmp_path, "groups.launch.yaml", "\n".join(lines) + "\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert only_error(caught).startswith(f"{path}:") and only_error(caught).endswith(TOO_DEEP)


def test_aliases_cannot_nest_deeper_than_the_limit(tmp_path: Path) -> None:
    # Each alias is only a few levels deep where it is written, but they nest in each other.
    lines = ["launch:", "  - let: {name: a0, value: x}"]
    previous = "[1]"
    for i in range(1, 30):
        lines.append(f"  - group: {{children: [{{group: &g{i} [[[{previous}]]]}}]}}")
        previous = f"*g{i}"
    path = write(tmp_path, "aliases.launch.yaml", "\n".join(lines) + "\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert only_error(caught).endswith(TOO_DEEP)


def test_an_alias_inside_itself_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "cycle.launch.yaml", "launch: &all\n  - group: *all\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert only_error(caught) == f"{path}:1: an alias refers to a mapping or list it is part of"


def test_a_long_chain_of_includes_stops_at_the_limit_naming_the_file(tmp_path: Path) -> None:
    count = 1000
    for i in range(count):
        write(tmp_path, f"f{i}.launch.yaml", f"launch:\n  - include: {{file: f{i + 1}.launch.yaml}}\n")
    write(tmp_path, f"f{count}.launch.yaml", "launch:\n  - node: {exec: talker}\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(tmp_path / "f0.launch.yaml")
    assert only_error(caught) == (
        f"{tmp_path / f'f{MAX_NESTING}.launch.yaml'}:2: include: groups and includes nested more than "
        f"{MAX_NESTING} levels deep (the limit)"
    )
    # below the limit the chain resolves
    write(tmp_path, f"f{MAX_NESTING - 1}.launch.yaml", "launch:\n  - node: {exec: talker}\n")
    assert len(parse_launch_file(tmp_path / "f0.launch.yaml").processes) == 1


def test_groups_in_each_included_file_count_towards_the_limit(tmp_path: Path) -> None:
    def groups_then(last: str) -> str:
        lines = ["launch:"] + [f"{'  ' * (2 * i + 1)}- group:" for i in range(20)]
        return "\n".join(lines) + f"\n{'  ' * 41}- {last}\n"

    for i in range(5):
        write(tmp_path, f"g{i}.launch.yaml", groups_then(f"include: {{file: g{i + 1}.launch.yaml}}"))
    write(tmp_path, "g5.launch.yaml", groups_then("node: {exec: talker}"))
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(tmp_path / "g0.launch.yaml")
    assert f"groups and includes nested more than {MAX_NESTING} levels deep" in only_error(caught)
    assert only_error(caught).startswith(f"{tmp_path / 'g3.launch.yaml'}:")  # 3 * 21 + 1 levels in


def test_a_deep_file_through_the_cli_and_lockstep_replay_is_one_line_exit_2(tmp_path: Path) -> None:
    path = deep_list_file(tmp_path, 1000)
    for args in (
        ["launch", str(path)],
        ["launch", str(path), "--print"],
        ["bag", "play", str(tmp_path / "any.mcap"), "--lockstep", "--graph", str(path)],
    ):
        result = cli(*args)
        assert result.returncode == 2, (args, result.stderr)
        command = args[0] if args[0] == "launch" else "bag"
        assert result.stderr.strip().splitlines() == [f"physpose {command}: error: {path}:2: {TOO_DEEP}"], args


# -- size ------------------------------------------------------------------------------------------


def fan_out(directory: Path, levels: int, width: int) -> Path:
    """A few small files whose includes multiply: width**levels talker processes."""
    includes = "\n".join("  - include: {file: level{n}.launch.yaml}" for _ in range(width))
    for level in range(levels):
        text = "launch:\n" + includes.replace("{n}", str(level + 1)) + "\n"
        write(directory, f"level{level}.launch.yaml", text)
    node = "launch:\n  - node: {exec: talker, param: [{name: rate_hz, value: 1.0}]}\n"
    write(directory, f"level{levels}.launch.yaml", node)
    return directory / "level0.launch.yaml"


def test_a_small_file_fanning_out_to_729_processes_is_refused(tmp_path: Path) -> None:
    top = fan_out(tmp_path, 6, 3)
    assert sum(p.stat().st_size for p in tmp_path.glob("*.yaml")) < 1500
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(top)
    assert only_error(caught) == (
        f"{tmp_path / 'level6.launch.yaml'}:2: node: the launch would start more than "
        f"{DEFAULT_MAX_PROCESSES} processes (the limit; includes and groups multiply them; "
        "`physpose launch --max-processes N` raises it)"
    )
    # the user may allow it; every node is checked (the installed nodes are scanned once, not per node)
    assert len(parse_launch_file(top, max_processes=729).processes) == 729


def test_the_process_limit_on_the_command_line(tmp_path: Path) -> None:
    top = fan_out(tmp_path, 2, 3)  # 9 processes
    refused = cli("launch", str(top), "--max-processes", "8")
    assert refused.returncode == 2
    assert len(refused.stderr.strip().splitlines()) == 1 and "more than 8 processes" in refused.stderr
    allowed = cli("launch", str(top), "--print", "--max-processes", "9")
    assert allowed.returncode == 0, allowed.stderr
    assert "processes: 9" in allowed.stdout
    bad = cli("launch", str(top), "--print", "--max-processes", "0")
    assert bad.returncode == 2 and "expected an integer >= 1" in bad.stderr


def test_aliases_repeating_actions_are_bounded(tmp_path: Path) -> None:
    # 3**12 lets through aliases, in a group switched off: nothing would start, but reading never ends.
    lines = ["launch:", "  - group:", "      if: 'false'", "      children:"]
    lines.append("        - let: &a0 {name: x, value: '1'}")
    for i in range(1, 13):
        inner = "{let: *a0}" if i == 1 else f"{{group: *a{i - 1}}}"
        lines.append(f"        - group: &a{i} [{inner}, {inner}, {inner}]")
    path = write(tmp_path, "laughs.launch.yaml", "\n".join(lines) + "\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert f"YAML aliases expand to more than {MAX_ALIAS_EXPANSION} nodes" in only_error(caught)
    with pytest.raises(LaunchError, match="YAML aliases expand"):  # --show-args reads the same YAML
        declared_arguments(path)


def test_repeated_actions_without_aliases_are_bounded(tmp_path: Path) -> None:
    lines = ["launch:"] + ["  - let: {name: x, value: '1'}"] * (MAX_ACTIONS + 1)
    path = write(tmp_path, "many.launch.yaml", "\n".join(lines) + "\n")
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert f"more than {MAX_ACTIONS} actions and parameters to read (the limit" in only_error(caught)


def test_show_args_of_a_file_of_aliases_returns(tmp_path: Path) -> None:
    lines = ["launch:", "  - arg: &a0 {name: x, default: '1'}"]
    for i in range(1, 25):  # 2**24 groups if every alias were walked again
        lines.append(f"  - group: &a{i} [{{group: *a{i - 1}}}, {{group: *a{i - 1}}}]" if i > 1 else "  - group: &a1 []")
    path = write(tmp_path, "args.launch.yaml", "\n".join(lines) + "\n")
    with pytest.raises(LaunchError, match=f"more than {MAX_ALIAS_EXPANSION} nodes beyond the file's own"):
        declared_arguments(path)  # refused when read, before anything walks it


# -- environment -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    [
        "PYTHONPATH",
        "PYTHONSTARTUP",
        "PYTHONHOME",
        "PYTHONINSPECT",
        "PYTHONUSERBASE",
        "PYTHONEXECUTABLE",
        "PYTHONPYCACHEPREFIX",
        "PYTHONWARNINGS",
        "PYTHONBREAKPOINT",
        "PYTHONPLATLIBDIR",
        "PYTHONSOMETHINGNEW",
        "LD_PRELOAD",
        "LD_LIBRARY_PATH",
        "LD_AUDIT",
        "DYLD_INSERT_LIBRARIES",
        "HOME",
        "GCONV_PATH",
        "OPENSSL_CONF",
        "PHYSPOSE_ZENOH_CONFIG",
    ],
)
def test_variables_that_change_what_code_loads_are_refused(tmp_path: Path, name: str) -> None:
    path = write(
        tmp_path,
        "env.launch.yaml",
        f"""
        launch:
          - node:
              exec: talker
              env:
                - {{name: RATE_LABEL, value: fast}}
                - {{name: {name}, value: /tmp/somewhere}}
        """,
    )
    assert loader_variable_reason(name) is not None
    with pytest.raises(LaunchError) as caught:
        parse_launch_file(path)
    assert only_error(caught).startswith(f"{path}:6: node.env[1].name: a launch file cannot set {name}: ")
    assert only_error(caught).endswith("(`physpose launch --allow-loader-env` allows it)")
    allowed = parse_launch_file(path, allow_loader_env=True)
    assert dict(allowed.processes[0].env) == {"RATE_LABEL": "fast", name: "/tmp/somewhere"}


@pytest.mark.parametrize(
    "name",
    ["PYTHONUNBUFFERED", "PYTHONIOENCODING", "PYTHONSAFEPATH", "PYTHONNOUSERSITE", "OMP_NUM_THREADS", "RUST_LOG"],
)
def test_other_variables_are_allowed(name: str) -> None:
    assert loader_variable_reason(name) is None


def test_a_variable_name_from_a_substitution_is_checked_too(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "env.launch.yaml",
        """
        launch:
          - arg: {name: var, default: LD_PRELOAD}
          - node: {exec: talker, env: [{name: $(var var), value: /x.so}]}
        """,
    )
    with pytest.raises(LaunchError, match="cannot set LD_PRELOAD"):
        parse_launch_file(path)
