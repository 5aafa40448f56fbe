"""Check that SAPIEN finds a Vulkan device and renders one frame; exit 1 with advice if not."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.vulkan import RenderDeviceError, check_sapien_renders, configure_vulkan  # noqa: E402


def main() -> int:
    configure_vulkan()
    try:
        info = check_sapien_renders()
    except RenderDeviceError as exc:
        print(f"setup: {exc}", file=sys.stderr)
        return 1
    print(f"setup: SAPIEN renders ({info})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
