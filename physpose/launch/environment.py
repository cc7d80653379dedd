"""Which environment variables a launch file may set: none that change what code a child loads.

A launch file starts `python -m physpose run|container` and nothing else, so it cannot run code of
its own. An `env` entry could undo that: PYTHONPATH puts a folder's modules (and node plugins) in
front of the installed ones, LD_PRELOAD makes the dynamic loader run a library, and so on. Such
variables are refused unless the user of `physpose launch` allows them (`--allow-loader-env`).

Every PYTHON* variable is refused except a few that only tune the interpreter (buffering, encodings,
hashing, diagnostics) or take code paths away (PYTHONNOUSERSITE, PYTHONSAFEPATH); so is every LD_*
and DYLD_* variable, and a few others that name code to load.
"""

from __future__ import annotations

__all__ = ["HARMLESS_PYTHON_VARIABLES", "loader_variable_reason"]

# PYTHON* variables that cannot make the interpreter import or run anything it would not otherwise.
HARMLESS_PYTHON_VARIABLES = frozenset(
    {
        "PYTHONUNBUFFERED",
        "PYTHONIOENCODING",
        "PYTHONUTF8",
        "PYTHONHASHSEED",
        "PYTHONFAULTHANDLER",
        "PYTHONTRACEMALLOC",
        "PYTHONMALLOC",
        "PYTHONDEVMODE",
        "PYTHONDONTWRITEBYTECODE",
        "PYTHONNOUSERSITE",  # fewer paths: no user site-packages
        "PYTHONSAFEPATH",  # fewer paths: no script folder or working directory on sys.path
    }
)

_OTHERS = {
    "HOME": "it moves the user site-packages, whose .pth files Python runs at start",
    "GCONV_PATH": "glibc loads character-set conversion modules (shared libraries) from it",
    "OPENSSL_CONF": "an OpenSSL configuration can load engines and providers (shared libraries)",
    "OPENSSL_ENGINES": "OpenSSL loads engines (shared libraries) from it",
    "OPENSSL_MODULES": "OpenSSL loads providers (shared libraries) from it",
    "PHYSPOSE_ZENOH_CONFIG": "a Zenoh configuration can name plugin libraries to load",
}


def loader_variable_reason(name: str) -> str | None:
    """Why a launch file may not set `name`, or None when it may."""
    if name.startswith("PYTHON") and name not in HARMLESS_PYTHON_VARIABLES:
        return "it changes what the child's Python interpreter imports or runs"
    if name.startswith(("LD_", "DYLD_")):
        return "it changes what the dynamic loader loads into the child"
    return _OTHERS.get(name)
