"""``python -m learning``: see :mod:`learning.cli`."""

import sys

from learning.cli import main

sys.exit(main())
