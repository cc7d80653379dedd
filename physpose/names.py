"""ROS 2 names: validation, expansion of relative and private (`~`) names, and remapping.

Follows the ROS 2 design article "Topic and Service name mapping": tokens of letters, digits and
underscores that do not start with a digit, separated by single slashes; `~` is the node's private
namespace; `{node}` and `{ns}` substitute the node name and namespace.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from physpose.errors import PhysposeError

__all__ = [
    "InvalidNameError",
    "Remapping",
    "expand_topic_name",
    "fully_qualified_node_name",
    "parse_remapping",
    "remap_topic",
    "validate_namespace",
    "validate_node_name",
    "validate_topic_name",
]

_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class InvalidNameError(PhysposeError, ValueError):
    """A topic, node or namespace name that breaks the ROS 2 naming rules."""


def _check_tokens(name: str, what: str, original: str) -> None:
    body = name[1:] if name.startswith("/") else name
    if body == "":
        return
    for token in body.split("/"):
        if token == "":
            raise InvalidNameError(f"{what} {original!r} must not contain '//' or end with '/'")
        if not _TOKEN.fullmatch(token):
            raise InvalidNameError(
                f"{what} {original!r}: token {token!r} must be letters, digits and '_' and not start with a digit"
            )


def validate_node_name(name: str) -> str:
    """A node name is one token: letters, digits, underscores, not starting with a digit."""
    if not _NODE_NAME.fullmatch(name):
        raise InvalidNameError(f"node name {name!r} must be letters, digits and '_' and not start with a digit")
    return name


def validate_namespace(namespace: str) -> str:
    """Returns the namespace made absolute ('' and '/' are the root namespace)."""
    ns = namespace if namespace.startswith("/") else "/" + namespace
    if ns != "/" and ns.endswith("/"):
        raise InvalidNameError(f"namespace {namespace!r} must not end with '/'")
    _check_tokens(ns, "namespace", namespace)
    return ns


def validate_topic_name(name: str) -> str:
    """Checks a (possibly relative or private) topic name before expansion."""
    if name == "":
        raise InvalidNameError("topic name must not be empty")
    if name.startswith("~") and name != "~" and not name.startswith("~/"):
        raise InvalidNameError(f"topic name {name!r}: '~' must be followed by '/'")
    if name.endswith("/") and name not in ("/", "~/"):
        raise InvalidNameError(f"topic name {name!r} must not end with '/'")
    if name == "/":
        raise InvalidNameError("topic name '/' names no topic")
    if re.search(r"\{(?!node\}|ns\}|namespace\})[^}]*\}", name) or name.count("{") != name.count("}"):
        raise InvalidNameError(f"topic name {name!r}: only {{node}}, {{ns}} and {{namespace}} may be substituted")
    plain = re.sub(r"\{(node|ns|namespace)\}", "x", name)
    _check_tokens(plain.lstrip("~"), "topic name", name)
    return name


def fully_qualified_node_name(name: str, namespace: str) -> str:
    ns = validate_namespace(namespace)
    return f"{ns.rstrip('/')}/{validate_node_name(name)}"


def expand_topic_name(name: str, node_name: str, namespace: str) -> str:
    """The absolute name of `name` as seen from node `node_name` in `namespace`."""
    validate_topic_name(name)
    ns = validate_namespace(namespace)
    fqn = fully_qualified_node_name(node_name, ns)
    expanded = name.replace("{node}", node_name).replace("{ns}", ns).replace("{namespace}", ns)
    if expanded.startswith("~"):
        expanded = fqn + expanded[1:]
    elif not expanded.startswith("/"):
        expanded = f"{ns.rstrip('/')}/{expanded}"
    expanded = re.sub("/+", "/", expanded)
    _check_tokens(expanded, "topic name", name)
    return expanded


@dataclass(frozen=True)
class Remapping:
    """One rule `[node:]from:=to`; with a node prefix it applies to that node only."""

    source: str
    target: str
    node: str | None = None

    def __str__(self) -> str:
        prefix = f"{self.node}:" if self.node else ""
        return f"{prefix}{self.source}:={self.target}"


def parse_remapping(rule: str) -> Remapping:
    """Parses `from:=to` or `node:from:=to`."""
    if ":=" not in rule:
        raise InvalidNameError(f"remapping {rule!r} must have the form from:=to")
    left, target = rule.split(":=", 1)
    node: str | None = None
    if ":" in left:
        node, left = left.split(":", 1)
        validate_node_name(node)
    if left in ("__node", "__name", "__ns"):
        return Remapping(left, target, node)
    validate_topic_name(left)
    validate_topic_name(target)
    return Remapping(left, target, node)


def remap_topic(expanded: str, rules: Iterable[Remapping] | Mapping[str, str], node_name: str, namespace: str) -> str:
    """Applies the first matching rule to an already expanded topic name (ROS 2 semantics)."""
    if isinstance(rules, Mapping):
        rules = [Remapping(k, v) for k, v in rules.items()]
    for rule in rules:
        if rule.source.startswith("__") or (rule.node is not None and rule.node != node_name):
            continue
        if expand_topic_name(rule.source, node_name, namespace) == expanded:
            return expand_topic_name(rule.target, node_name, namespace)
    return expanded
