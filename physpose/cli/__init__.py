"""The `physpose` command line: one module per command, each adding its own argparse subparser."""

from physpose.errors import PhysposeError


class CliError(PhysposeError):
    """Bad input on the command line: printed as one line, exit code 2."""


__all__ = ["CliError"]
