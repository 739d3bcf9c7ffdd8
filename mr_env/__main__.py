"""Deprecated: ``python -m mrdamper`` (or the ``mrdamper`` command) is the command line now."""

import sys
import warnings

from mrdamper.cli import main

warnings.warn(
    "python -m mr_env is deprecated; use python -m mrdamper or the mrdamper command", DeprecationWarning, stacklevel=1
)
sys.exit(main())
