"""`physpose run EXEC`: one node in its own process."""

from __future__ import annotations

import argparse
import textwrap

from physpose.cli import CliError
from physpose.cli.common import add_zenoh_arguments, zenoh_settings
from physpose.launch.node_index import parameter_problems, params_file_values
from physpose.names import InvalidNameError, parse_remapping
from physpose.node import NodeNotFoundError, NodeSpec, ParameterError, load_node_class, params_of, run_nodes
from physpose.node.parameters import parse_assignment


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "run",
        help="run one node in this process",
        add_help=False,
        description="Run one node in its own process until Ctrl-C. "
        "`physpose run EXEC --help` lists the node's parameters.",
    )
    p.add_argument("-h", "--help", action="store_true", help="show this help (or the node's) and exit")
    p.add_argument("exec", nargs="?", help="node executable, e.g. talker")
    p.add_argument("--pkg", default="physpose", help="package that provides the node")
    p.add_argument("--name", help="node name (default: the node's own)")
    p.add_argument("--namespace", default="", help="namespace of the node")
    p.add_argument("-p", "--param", action="append", default=[], metavar="KEY:=VALUE", help="parameter value")
    p.add_argument("-r", "--remap", action="append", default=[], metavar="FROM:=TO", help="topic remapping")
    p.add_argument("--params-file", action="append", default=[], metavar="FILE", help="ROS 2 parameters YAML")
    add_zenoh_arguments(p)
    p.set_defaults(func=_run, parser=p)


def node_help(pkg: str, executable: str) -> str:
    cls = load_node_class(pkg, executable)
    lines = [f"{pkg}/{executable}: {textwrap.dedent(cls.__doc__ or '').strip()}", "", "parameters:"]
    for d in params_of(cls):
        lines.append(f"  {d.name} ({d.type_name}, default {d.default!r})")
        if d.description:
            lines.append(f"      {d.description}")
        if d.constraint_text:
            lines.append(f"      {d.constraint_text}")
    return "\n".join(lines)


def spec_from_args(args: argparse.Namespace) -> NodeSpec:
    try:
        parameters = dict(parse_assignment(a) for a in args.param)
        for rule in args.remap:
            parse_remapping(rule)
    except (ParameterError, InvalidNameError) as err:
        raise CliError(str(err)) from err
    return NodeSpec(
        exec=args.exec,
        pkg=args.pkg,
        name=args.name,
        namespace=args.namespace,
        parameters=parameters,
        remappings=tuple(args.remap),
        params_files=tuple(args.params_file),
    )


def check_parameters(spec: NodeSpec) -> None:
    """Parameters the node does not declare, or of the wrong type: one CliError (exit 2), before the
    node joins the network; what the node itself refuses (a negative rate, say) is its own start failure.
    """
    problems: list[str] = []
    try:
        for path in spec.params_files:
            values = params_file_values(path, spec.name or spec.exec, spec.namespace)
            found = parameter_problems(spec.pkg, spec.exec, values)
            problems += [f"--params-file {path}: {message}" for _, _, message in found]
    except ParameterError as err:
        raise CliError(str(err)) from err
    for name, _, message in parameter_problems(spec.pkg, spec.exec, spec.parameters):
        problems.append(f"-p {name}: {message}" if name is not None else message)
    if problems:
        raise CliError("; ".join(problems))


def _run(args: argparse.Namespace) -> int:
    if args.help or not args.exec:
        if args.exec:
            try:
                print(node_help(args.pkg, args.exec))
            except NodeNotFoundError as err:
                raise CliError(str(err)) from err
        else:
            args.parser.print_help()
        return 0 if args.help else 2
    try:
        load_node_class(args.pkg, args.exec)
    except NodeNotFoundError as err:
        raise CliError(str(err)) from err
    spec = spec_from_args(args)
    check_parameters(spec)
    return run_nodes([spec], zenoh_settings(args))
