"""Deprecated: the command line moved to :mod:`mrdamper.cli` (``mrdamper`` is unchanged); this alias goes in
the next release."""

import warnings

from mrdamper.cli import SUBCOMMANDS, build_parser, main

warnings.warn(
    "mr_env.cli moved to mrdamper.cli; import it from there (mr_env.cli goes in the next release)",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["SUBCOMMANDS", "build_parser", "main"]
