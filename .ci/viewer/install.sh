#!/usr/bin/env bash
# Installs what .ci/viewer/screenshot.py needs, pinned, or fails:
#   chromium (Debian 12's package; Playwright never downloads a browser here)
#   playwright and pillow (PyPI); rerun-sdk is pinned by .ci/run itself.
# Override a pin with CHROMIUM_VERSION=... / PLAYWRIGHT_VERSION=... if Debian moved on.
set -euo pipefail

CHROMIUM_VERSION="${CHROMIUM_VERSION:-156.0.8078.149-1~deb12u1}"
PLAYWRIGHT_VERSION="${PLAYWRIGHT_VERSION:-1.66.0}"
PILLOW_VERSION="${PILLOW_VERSION:-13.0.0}"

have="$(dpkg-query -W -f='${Version}' chromium 2>/dev/null || true)"
if [ "$have" != "$CHROMIUM_VERSION" ]; then
  export DEBIAN_FRONTEND=noninteractive
  timeout 600 apt-get update -qq >/dev/null \
    || { echo "FAILED: apt-get update"; exit 1; }
  # chromium-common comes from the same source package and must match.
  timeout 900 apt-get install -y -qq \
      "chromium=$CHROMIUM_VERSION" "chromium-common=$CHROMIUM_VERSION" >/dev/null \
    || { echo "FAILED: could not install chromium=$CHROMIUM_VERSION (apt-cache policy chromium lists what Debian has)"; exit 1; }
fi

timeout 600 python3 -m pip install -q --disable-pip-version-check --root-user-action=ignore \
    "playwright==$PLAYWRIGHT_VERSION" "pillow==$PILLOW_VERSION" \
  || { echo "FAILED: could not install playwright==$PLAYWRIGHT_VERSION pillow==$PILLOW_VERSION"; exit 1; }

/usr/bin/chromium --version 2>/dev/null | grep -q "${CHROMIUM_VERSION%%-*}" \
  || { echo "FAILED: /usr/bin/chromium is not $CHROMIUM_VERSION"; exit 1; }
python3 -c "import playwright.sync_api, PIL" \
  || { echo "FAILED: playwright / pillow do not import"; exit 1; }
echo "viewer tools: chromium $CHROMIUM_VERSION, playwright $PLAYWRIGHT_VERSION, pillow $PILLOW_VERSION"
