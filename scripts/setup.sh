#!/usr/bin/env bash
# One-shot, idempotent setup: .venv with baltazar installed editable (+ test tools), a single
# headless OpenCV, and a Vulkan driver SAPIEN can render with. Re-running is quick: pip is
# skipped while .venv/.baltazar-stamp matches the current inputs.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=.venv
STAMP=$VENV/.baltazar-stamp
say() { echo "[setup] $*"; }

"$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' ||
    { say "need Python >= 3.11, $PYTHON is $("$PYTHON" -V 2>&1)"; exit 1; }

# The editable install maps each top-level package found at install time, so a package dir
# created later (e.g. skills/) needs a reinstall: hash it into the stamp with pyproject.toml.
stamp_hash() {
    { cat pyproject.toml; ls -d ./*/__init__.py 2>/dev/null || true; } | sha256sum | cut -d' ' -f1
}

if [[ ! -x $VENV/bin/python ]] || ! $VENV/bin/python -c '' 2>/dev/null; then
    say "creating $VENV"
    rm -rf "$VENV"
    "$PYTHON" -m venv "$VENV"
fi

if [[ -f $STAMP && $(cat "$STAMP") == "$(stamp_hash)" ]]; then
    say "python deps up to date (stamp matches)"
else
    rm -f "$STAMP"
    $VENV/bin/python -m pip install -q --upgrade pip
    $VENV/bin/python -m pip install -q -e '.[test]'

    # sapien depends on opencv-python (GUI build), we want opencv-python-headless; both unpack
    # into the same cv2/ folder, so removing either breaks cv2. Remove both, then put back only
    # the headless wheel at the version pip resolved.
    CV_VER=$($VENV/bin/python -c 'import importlib.metadata as m; print(m.version("opencv-python-headless"))')
    $VENV/bin/python -m pip uninstall -q -y opencv-python opencv-python-headless
    $VENV/bin/python -m pip install -q --no-deps --force-reinstall "opencv-python-headless==$CV_VER"

    $VENV/bin/python - <<'PY'
import importlib.metadata as md
import re

import cv2

names = {d.metadata["Name"].lower() for d in md.distributions()}
assert "opencv-python" not in names, "opencv-python (GUI build) is still installed"
gui = re.search(r"GUI:\s*(\S+)", cv2.getBuildInformation())
assert gui and gui.group(1) == "NONE", f"cv2 has a GUI backend: {gui and gui.group(0)}"
import sapien  # noqa: F401,E402  (must still import with the headless cv2)

print(f"[setup] cv2 {cv2.__version__} headless OK, sapien {md.version('sapien')} imports")
PY
    stamp_hash > "$STAMP"
fi

bash scripts/install_vulkan.sh
say "done"
