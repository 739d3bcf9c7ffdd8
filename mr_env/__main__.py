"""``python -m mr_env`` is the ``mrdamper`` command."""

import sys

from mr_env.cli import main

sys.exit(main())
