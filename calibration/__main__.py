"""Entry point: ``python -m calibration {capture-sim, intrinsics, handeye} ...`` (see calibration.cli)."""

from calibration.cli import main

raise SystemExit(main())
