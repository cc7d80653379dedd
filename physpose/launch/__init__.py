"""YAML launch files (ROS 2 launch YAML syntax, plus `container`): parse, validate, resolve, supervise.

`parse_launch_file` turns a file and its `name:=value` arguments into a `LaunchDescription` (or a
`LaunchError` listing every problem with its file, line and key); `run_launch` starts it under a
`Supervisor`. Nothing in a launch file is code: it names registered nodes and gives them data, and
it cannot set environment variables that would change what code they load (`environment`).
"""

from physpose.launch.errors import Diagnostic, LaunchError
from physpose.launch.model import LaunchArgument, LaunchDescription, Location, NodeSpec, ProcessSpec, Respawn
from physpose.launch.parser import (
    DEFAULT_MAX_PROCESSES,
    declared_arguments,
    parse_cli_arguments,
    parse_launch_file,
)
from physpose.launch.runner import run_launch
from physpose.launch.supervisor import ProcessConfig, Supervisor

__all__ = [
    "DEFAULT_MAX_PROCESSES",
    "Diagnostic",
    "LaunchArgument",
    "LaunchDescription",
    "LaunchError",
    "Location",
    "NodeSpec",
    "ProcessConfig",
    "ProcessSpec",
    "Respawn",
    "Supervisor",
    "declared_arguments",
    "parse_cli_arguments",
    "parse_launch_file",
    "run_launch",
]
