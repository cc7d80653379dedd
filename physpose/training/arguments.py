"""A training script's arguments: one dataclass, a --option per field with its help (CleanRL's shape).
No torch here: the CLI lists the options before importing a script."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any, TypeVar

__all__ = ["add_dataclass_arguments", "arg", "dataclass_from_namespace"]

T = TypeVar("T")


def arg(default: Any, help: str) -> Any:
    """A dataclass field with its --help text."""
    return dataclasses.field(default=default, metadata={"help": help})


def add_dataclass_arguments(p: argparse.ArgumentParser, cls: type[Any]) -> None:
    """One --option per field of `cls`, typed by its default (a bool default: a flag)."""
    for f in dataclasses.fields(cls):
        flag = f"--{f.name.replace('_', '-')}"
        helptext = f"{f.metadata.get('help', '')} (default {f.default})".strip()
        if isinstance(f.default, bool):
            p.add_argument(flag, action="store_true", help=helptext)
        else:
            kind = type(f.default) if f.default is not None else str
            p.add_argument(flag, type=kind, default=f.default, help=helptext)


def dataclass_from_namespace(cls: type[T], ns: argparse.Namespace) -> T:
    return cls(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(cls)})  # type: ignore[arg-type]
