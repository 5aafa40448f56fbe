"""Choose the Vulkan driver before SAPIEN starts, and check that it renders.

SAPIEN 3.0.3 renders through Vulkan.  On a machine without a GPU the driver is
Mesa's software rasteriser lavapipe (Mesa >= 25 is needed); on a machine with an
NVIDIA GPU the NVIDIA driver must keep being used.  So the loader is pointed at
lavapipe's ICD file only when no NVIDIA device is present and the user has not
chosen a driver themselves (``VK_ICD_FILENAMES`` / ``VK_DRIVER_FILES``).
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

from common.errors import SetupError

ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")


class RenderDeviceError(SetupError):
    """SAPIEN could not find or use a Vulkan rendering device (a CLI reports it in one line, exit status 2)."""


def has_nvidia_gpu() -> bool:
    """True when an NVIDIA kernel device node is present."""
    return Path("/dev/nvidia0").exists() or Path("/proc/driver/nvidia/version").exists()


def lavapipe_icd() -> str | None:
    """Path of Mesa's lavapipe ICD JSON file, or None."""
    for d in ICD_DIRS:
        for f in sorted(glob.glob(os.path.join(d, "lvp_icd*.json"))):
            return f
    return None


def configure_vulkan() -> str:
    """Point the Vulkan loader at lavapipe when no GPU driver applies; return a description."""
    if os.environ.get("VK_ICD_FILENAMES") == lavapipe_icd() and os.environ.get("_TOOLKIT_SET_ICD"):
        return f"lavapipe ({os.environ['VK_ICD_FILENAMES']})"
    for var in ("VK_ICD_FILENAMES", "VK_DRIVER_FILES"):
        if os.environ.get(var):
            return f"{var}={os.environ[var]} (set by the user)"
    if has_nvidia_gpu():
        return "NVIDIA GPU present: using the system Vulkan drivers"
    icd = lavapipe_icd()
    if icd is None:
        return "no NVIDIA GPU and no lavapipe ICD found: relying on the loader's default"
    os.environ["VK_ICD_FILENAMES"] = icd
    os.environ["_TOOLKIT_SET_ICD"] = "1"
    os.environ.setdefault("LP_NUM_THREADS", str(os.cpu_count() or 1))
    return f"lavapipe ({icd})"


def check_sapien_renders() -> str:
    """Render a 64x48 frame with SAPIEN; raise RenderDeviceError with advice on failure."""
    driver = configure_vulkan()
    try:
        import sapien

        scene = sapien.Scene()
        cam = scene.add_camera("probe", 64, 48, 1.0, 0.01, 10.0)
        scene.update_render()
        cam.take_picture()
        cam.get_picture("Color")
    except Exception as exc:  # SAPIEN raises plain RuntimeError for every device problem
        raise RenderDeviceError(
            f"SAPIEN cannot render ({exc}); driver: {driver}. On Debian 12 install Mesa >= 25 from "
            "bookworm-backports (scripts/setup_system.sh does), or use --renderer pyrender"
        ) from exc
    return f"driver: {driver}"
