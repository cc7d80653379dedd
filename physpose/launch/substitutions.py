"""Substitutions in launch file strings: `$(var x)`, `$(env X default)`, `$(find-pkg-share physpose)`.

The ROS 2 launch frontend syntax: `$(name arg ...)`, arguments separated by spaces, quoted with single
quotes when they contain spaces, substitutions nested inside arguments. Only substitutions that read
data are offered; `eval` and `command` would run code from a launch file, so they are refused by name.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from physpose.errors import PhysposeError
from physpose.resources import share_dir

__all__ = [
    "SUBSTITUTIONS",
    "SubstitutionContext",
    "SubstitutionError",
    "UndefinedVariable",
    "has_substitutions",
    "substitute",
]

SUBSTITUTIONS = ("var", "env", "optenv", "find-pkg-share", "dirname", "filename")
_REFUSED = {
    "eval": "$(eval ...) would run Python from the launch file; a launch file is data",
    "command": "$(command ...) would run a program from the launch file; a launch file is data",
}


class SubstitutionError(PhysposeError, ValueError):
    """A substitution that cannot be parsed or evaluated (the parser adds file, line and key)."""


class UndefinedVariable(SubstitutionError):
    """`$(var NAME)` of a name no arg or let defines."""

    def __init__(self, message: str, name: str) -> None:
        super().__init__(message)
        self.name = name


@dataclass(frozen=True)
class SubstitutionContext:
    """What substitutions read: launch configurations, the environment, the current file."""

    configurations: Mapping[str, str]
    file: Path
    environ: Mapping[str, str] = field(default_factory=lambda: dict(os.environ))


def has_substitutions(text: str) -> bool:
    return "$(" in text


def substitute(text: str, context: SubstitutionContext) -> str:
    """Evaluates every `$(...)` in `text`."""
    value, end = _evaluate(text, 0, context, nested=False)
    assert end == len(text)
    return value


def _evaluate(text: str, pos: int, context: SubstitutionContext, *, nested: bool) -> tuple[str, int]:
    """Evaluates literal text and substitutions from `pos`; in an argument, stops at space or `)`."""
    out: list[str] = []
    while pos < len(text):
        if text.startswith("$(", pos):
            value, pos = _call(text, pos + 2, context)
            out.append(value)
        elif nested and text[pos] in " )":
            break
        elif nested and text[pos] == "'":
            close = text.find("'", pos + 1)
            if close < 0:
                raise SubstitutionError(f"unterminated quote in {text!r}")
            # quoted text may itself hold substitutions
            out.append(substitute(text[pos + 1 : close], context))
            pos = close + 1
        else:
            out.append(text[pos])
            pos += 1
    return "".join(out), pos


def _call(text: str, pos: int, context: SubstitutionContext) -> tuple[str, int]:
    """Parses `name arg ...)` after `$(` and evaluates it."""
    start = pos
    while pos < len(text) and text[pos] not in " )":
        pos += 1
    name = text[start:pos]
    if name in _REFUSED:
        raise SubstitutionError(_REFUSED[name])
    if name not in SUBSTITUTIONS:
        raise SubstitutionError(f"unknown substitution '$({name})' (supported: {', '.join(SUBSTITUTIONS)})")
    args: list[str] = []
    while True:
        while pos < len(text) and text[pos] == " ":
            pos += 1
        if pos >= len(text):
            raise SubstitutionError(f"unterminated substitution '$({text[start:]}' (missing ')')")
        if text[pos] == ")":
            pos += 1
            break
        arg, pos = _evaluate(text, pos, context, nested=True)
        args.append(arg)
    return _apply(name, args, context), pos


def _arity(name: str, args: list[str], low: int, high: int, usage: str) -> None:
    if not low <= len(args) <= high:
        raise SubstitutionError(f"$({name}) takes {usage}, got {len(args)} argument(s)")


def _apply(name: str, args: list[str], context: SubstitutionContext) -> str:
    if name == "var":
        _arity(name, args, 1, 1, "one argument: $(var NAME)")
        if args[0] not in context.configurations:
            known = ", ".join(sorted(context.configurations)) or "none"
            message = f"$(var {args[0]}): no argument or let named {args[0]!r} (defined: {known})"
            raise UndefinedVariable(message, args[0])
        return context.configurations[args[0]]
    if name in ("env", "optenv"):
        _arity(name, args, 1, 2, f"a name and an optional default: $({name} NAME [DEFAULT])")
        if args[0] in context.environ:
            return context.environ[args[0]]
        if len(args) == 2:
            return args[1]
        if name == "optenv":
            return ""
        raise SubstitutionError(f"$(env {args[0]}): environment variable {args[0]!r} is not set and has no default")
    if name == "find-pkg-share":
        _arity(name, args, 1, 1, "one argument: $(find-pkg-share PACKAGE)")
        if args[0] != "physpose":
            raise SubstitutionError(f"$(find-pkg-share {args[0]}): unknown package (only 'physpose' is known)")
        try:
            return str(share_dir())
        except FileNotFoundError as err:
            raise SubstitutionError(str(err)) from None
    if name == "dirname":
        _arity(name, args, 0, 0, "no arguments")
        return str(context.file.resolve().parent)
    if name == "filename":
        _arity(name, args, 0, 0, "no arguments")
        return str(context.file.resolve())
    raise AssertionError(name)  # _call admits only the names above
