"""``python -m pose estimate ...`` / ``python -m pose eval ...``; see :mod:`pose.cli`."""

from pose.cli import main

raise SystemExit(main())
