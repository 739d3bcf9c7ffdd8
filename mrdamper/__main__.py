"""``python -m mrdamper`` is the ``mrdamper`` command."""

import sys

from mrdamper.cli import main

sys.exit(main())
