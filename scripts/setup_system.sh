#!/usr/bin/env bash
# Install the system packages the toolkit needs to render without a GPU.
#
# SAPIEN 3.0.3 renders on the CPU through Mesa's lavapipe Vulkan driver, which
# must come from Mesa >= 25 (Debian 12 stock Mesa 22.3.6 lacks descriptor
# indexing: "failed to find a rendering device").  Debian 12 gets Mesa from
# bookworm-backports; Debian 13 ships a recent enough Mesa.  pyrender renders
# headless through EGL (libegl1 + Mesa's EGL).  Idempotent: does nothing when
# everything is already there.
set -euo pipefail

SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi

# chromium: the browser of the recorder's GUI test (tests/recorder/test_web.py, driven by Playwright)
need_pkgs=(mesa-vulkan-drivers libvulkan1 vulkan-tools libegl1 libegl-mesa0 libgl1 libgles2 libglib2.0-0 libgomp1 chromium)

if [ ! -r /etc/debian_version ]; then
    echo "setup: not a Debian system; install Mesa >= 25 (lavapipe), libvulkan1 and EGL yourself" >&2
    exit 0
fi
major="$(cut -d. -f1 /etc/debian_version)"

mesa_version() {
    dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | sed -E 's/^([0-9]+:)?([0-9]+).*/\2/'
}

missing=()
for p in "${need_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
have_mesa="$(mesa_version || true)"

if [ "${#missing[@]}" -eq 0 ] && [ -n "$have_mesa" ] && [ "$have_mesa" -ge 25 ]; then
    echo "setup: system packages present (mesa-vulkan-drivers $have_mesa.x)"
    exit 0
fi

if [ "$major" = "12" ] || grep -q bookworm /etc/os-release 2>/dev/null; then
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
        echo "setup: adding bookworm-backports to apt sources (for Mesa 25)"
        echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.list >/dev/null
    fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports \
        mesa-vulkan-drivers libegl-mesa0 libgl1-mesa-dri libglx-mesa0 libgbm1 >/dev/null
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
else
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

have_mesa="$(mesa_version || true)"
if [ -z "$have_mesa" ] || [ "$have_mesa" -lt 25 ]; then
    echo "setup: mesa-vulkan-drivers is ${have_mesa:-missing}, SAPIEN needs Mesa >= 25 (lavapipe)" >&2
    exit 1
fi
echo "setup: system packages installed (mesa-vulkan-drivers $have_mesa.x)"
