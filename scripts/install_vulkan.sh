#!/usr/bin/env bash
# Make sure SAPIEN has a Vulkan driver to render with.
# - NVIDIA GPU present: use its driver, do nothing.
# - Otherwise: Mesa lavapipe (software Vulkan, mesa-vulkan-drivers) >= 24.3 plus the loader (libvulkan1).
#   That is newer than bookworm's 22.3, so on Debian 12 it comes from bookworm-backports.
# Then check that SAPIEN really renders offscreen (skipped if the venv's python is missing).
set -euo pipefail
cd "$(dirname "$0")/.."

MIN_MESA=24.3
PY=${PYTHON:-.venv/bin/python}
export DEBIAN_FRONTEND=noninteractive

say() { echo "[install_vulkan] $*"; }

if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi >/dev/null 2>&1; then
    say "NVIDIA driver present; nothing to do."
    exit 0
fi

# Installed version of a Debian package, empty if not installed.
pkg_version() {
    { dpkg-query -W -f='${db:Status-Status} ${Version}\n' "$1" 2>/dev/null || true; } | awk '$1=="installed"{print $2}'
}

have_driver() {
    local mesa loader
    command -v dpkg-query >/dev/null 2>&1 || return 1
    mesa=$(pkg_version mesa-vulkan-drivers); loader=$(pkg_version libvulkan1)
    [[ -n "$mesa" && -n "$loader" ]] && dpkg --compare-versions "$mesa" ge "$MIN_MESA"
}

if have_driver; then
    say "lavapipe already installed: mesa-vulkan-drivers $(pkg_version mesa-vulkan-drivers)"
else
    # root runs apt directly; otherwise via sudo when there is one.
    SUDO=()
    if [[ $(id -u) -ne 0 ]] && command -v sudo >/dev/null 2>&1; then SUDO=(sudo -E); fi
    # shellcheck disable=SC1091
    . /etc/os-release
    if [[ "${ID:-}" == debian && "${VERSION_ID:-}" == 12 ]]; then
        # bookworm ships mesa 22.3; backports has a new enough one. -t makes its newer
        # dependencies (libllvm, libdrm, ...) come from backports too.
        if ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
            echo "deb http://deb.debian.org/debian bookworm-backports main" |
                "${SUDO[@]}" tee /etc/apt/sources.list.d/bookworm-backports.list >/dev/null
        fi
        "${SUDO[@]}" apt-get update -q
        "${SUDO[@]}" apt-get install -y -q -t bookworm-backports mesa-vulkan-drivers libvulkan1
    elif [[ "${ID:-}" == debian && "${VERSION_ID:-99}" -ge 13 ]] 2>/dev/null; then
        # trixie and newer (testing/sid have no VERSION_ID): the regular package is new enough.
        "${SUDO[@]}" apt-get update -q
        "${SUDO[@]}" apt-get install -y -q mesa-vulkan-drivers libvulkan1
    elif ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
        # Unknown system with some lavapipe: its version can't be checked here; the render check decides.
        say "unknown system (${PRETTY_NAME:-?}); found a lavapipe ICD, trying it"
    else
        say "no suitable Vulkan driver found: install Mesa lavapipe >= $MIN_MESA (mesa-vulkan-drivers) and the Vulkan loader (libvulkan1), or an NVIDIA driver."
        exit 1
    fi
    if [[ "${ID:-}" == debian ]]; then
        have_driver || { say "mesa-vulkan-drivers '$(pkg_version mesa-vulkan-drivers)' is older than $MIN_MESA"; exit 1; }
        say "installed mesa-vulkan-drivers $(pkg_version mesa-vulkan-drivers)"
    fi
fi

icds=(/usr/share/vulkan/icd.d/lvp_icd*.json)
[[ -e ${icds[0]} ]] || { say "lavapipe ICD json missing in /usr/share/vulkan/icd.d"; exit 1; }
say "lavapipe ICD: ${icds[*]} (mesa-vulkan-drivers $(pkg_version mesa-vulkan-drivers))"

# Offscreen render check. It takes a few seconds on lavapipe, so it is remembered in a stamp
# per (mesa, sapien) version pair. No env var is needed: with no GPU the Vulkan loader only
# finds lavapipe working, and SAPIEN renders offscreen without a display.
if [[ ! -x $PY ]]; then
    say "no $PY yet; skipping the SAPIEN render check (scripts/setup.sh runs it)"
    exit 0
fi
RENDER_STAMP=$(dirname "$PY")/../.baltazar-render-ok
want="mesa=$(pkg_version mesa-vulkan-drivers) $("$PY" -c 'import importlib.metadata as m; print("sapien=" + m.version("sapien"))')"
if [[ -f $RENDER_STAMP && $(cat "$RENDER_STAMP") == "$want" ]]; then
    say "SAPIEN render check already passed ($want)"
    exit 0
fi
"$PY" - <<'PY'
import sapien

scene = sapien.Scene()
scene.add_point_light([0, 0, 2], [1, 1, 1])
builder = scene.create_actor_builder()
builder.add_box_visual(half_size=[0.1, 0.1, 0.1], material=[1, 0, 0])
builder.build_static(name="box").set_pose(sapien.Pose([1, 0, 0]))
cam = scene.add_camera("c", 64, 48, 1.0, 0.01, 10)
scene.update_render()
cam.take_picture()
rgba = cam.get_picture("Color")
assert rgba.shape == (48, 64, 4), rgba.shape
assert rgba[..., :3].max() > 0, "rendered image is all black"
device = sapien.render.get_device_summary().splitlines()[0]
print(f"[install_vulkan] SAPIEN rendered {rgba.shape} offscreen on {device}")
PY
echo "$want" > "$RENDER_STAMP"
