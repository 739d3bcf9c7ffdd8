"""Reproduce the paper's Table I on the linear block (same as ``mrdamper table1``).

    python benchmarks/table1.py [--json out.json] [--markdown out.md] [--plot figs/]

See :mod:`controllers.table1` for the protocol and the options.
"""

from __future__ import annotations

import argparse
import sys

from controllers.table1 import add_arguments, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="table1", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
