"""``python -m mobman``: the ``mobman`` command without the console script."""

import sys

from mobman.cli import main

sys.exit(main())
