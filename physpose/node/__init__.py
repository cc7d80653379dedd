"""Nodes and how they run: Context, Node, parameters, clock, executors, the node registry."""

from physpose.bus import GraphWatcher, Publisher, SerializedMessage, Subscription, ZenohSettings
from physpose.node.clock import Clock
from physpose.node.context import Context
from physpose.node.executor import Executor, MultiThreadedExecutor, SingleThreadedExecutor, Spinner
from physpose.node.node import Node, NodeOptions, SkipCounter, Timer, params_of, throttle
from physpose.node.parameters import ParameterDescriptor, ParameterError, param
from physpose.node.registry import NodeNotFoundError, available_nodes, load_node_class
from physpose.node.runner import build_node, run_nodes
from physpose.node.spec import NodeSpec

__all__ = [
    "Clock",
    "Context",
    "Executor",
    "GraphWatcher",
    "MultiThreadedExecutor",
    "Node",
    "NodeNotFoundError",
    "NodeOptions",
    "NodeSpec",
    "ParameterDescriptor",
    "ParameterError",
    "Publisher",
    "SerializedMessage",
    "SingleThreadedExecutor",
    "SkipCounter",
    "Spinner",
    "Subscription",
    "Timer",
    "ZenohSettings",
    "available_nodes",
    "build_node",
    "load_node_class",
    "param",
    "params_of",
    "run_nodes",
    "throttle",
]
