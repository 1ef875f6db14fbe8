#!/usr/bin/env bash
# Builds (or reuses) the BEVScope environment and links it as ./.venv.
#
# The environment lives in a cache shared by every clone on the machine,
# keyed by the hash of requirements/constraints.txt and the Python version, so
# a second clone (which is what CI is) only makes a link. The mmcv wheel built
# from source is kept in a cache of its own keyed by the torch version: pip's
# wheel cache does not know which torch a wheel was compiled against.
#
#   bash tools/setup_env.sh            # idempotent; prints what it reuses
#   BEVSCOPE_CACHE=/path bash tools/setup_env.sh
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
constraints="$root/requirements/constraints.txt"
python=${PYTHON:-python3}
cache=${BEVSCOPE_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/bevscope}

pin() {  # pin NAME -> the version in constraints.txt
    sed -n "s/^$1==\([^ ]*\).*/\1/p" "$constraints"
}

log() { printf '[setup_env] %s\n' "$*"; }

# System libraries: a C++ toolchain for mmcv's ops and libusb for open3d.
need_apt=()
command -v g++ >/dev/null 2>&1 || need_apt+=(build-essential)
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || need_apt+=(libusb-1.0-0)
if [ ${#need_apt[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        log "installing system packages: ${need_apt[*]}"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}"
    else
        log "missing system packages: ${need_apt[*]} (install them as root)"
        exit 1
    fi
fi

pyver=$("$python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
key=$( (cat "$constraints"; echo "$pyver") | sha256sum | cut -c1-12)
env_dir="$cache/envs/py$pyver-$key"
torch_ver=$(pin torch)
wheel_dir="$cache/wheels/mmcv-$(pin mmcv)-torch$torch_ver-py$pyver"

link_venv() {
    if [ "$(readlink "$root/.venv" 2>/dev/null)" != "$env_dir" ]; then
        rm -rf "$root/.venv"
        ln -s "$env_dir" "$root/.venv"
    fi
}

if [ -f "$env_dir/.bevscope-complete" ]; then
    log "reusing environment $env_dir"
    link_venv
    exit 0
fi

mkdir -p "$cache/envs" "$wheel_dir"
# One set-up at a time per cache (two clones set up at once share the work).
exec 9>"$cache/.lock"
flock 9
if [ -f "$env_dir/.bevscope-complete" ]; then
    log "reusing environment $env_dir (built by another set-up)"
    link_venv
    exit 0
fi

log "building environment $env_dir"
rm -rf "$env_dir"
"$python" -m venv "$env_dir"
pip=("$env_dir/bin/python" -m pip install --disable-pip-version-check -q
     -c "$constraints")

"${pip[@]}" setuptools ninja wheel
"${pip[@]}" torch torchvision numpy
"${pip[@]}" mmengine

mmcv_wheel=$(ls "$wheel_dir"/mmcv-*.whl 2>/dev/null | head -n 1 || true)
if [ -z "$mmcv_wheel" ]; then
    log "building mmcv $(pin mmcv) with CPU ops against torch $torch_ver" \
        "(about 8 minutes on 2 cores)"
    tmp=$(mktemp -d)
    MMCV_WITH_OPS=1 FORCE_CUDA=0 MAX_JOBS=${MAX_JOBS:-2} \
        "$env_dir/bin/python" -m pip wheel --no-build-isolation --no-deps \
        --disable-pip-version-check -q -w "$tmp" "mmcv==$(pin mmcv)"
    built=$(ls "$tmp"/mmcv-*.whl)
    mv "$built" "$wheel_dir/$(basename "$built").part"
    mv "$wheel_dir/$(basename "$built").part" "$wheel_dir/$(basename "$built")"
    rm -rf "$tmp"
    mmcv_wheel="$wheel_dir/$(basename "$built")"
else
    log "reusing mmcv wheel $mmcv_wheel"
fi
"${pip[@]}" "$mmcv_wheel"

"${pip[@]}" mmdet mmdet3d nuscenes-devkit opencv-python \
    opencv-python-headless submitit pytest flake8 isort yapf
# Both OpenCV wheels write cv2/; reinstall the pinned one last so that the
# files on disk are one consistent build.
"${pip[@]}" --force-reinstall --no-deps opencv-python-headless

"$env_dir/bin/python" - <<'EOF'
import cv2, mmcv, mmdet, mmdet3d, mmengine, nuscenes, open3d, submitit, torch  # noqa
from mmcv.ops import MultiScaleDeformableAttention  # noqa: F401
print('[setup_env] torch', torch.__version__, 'mmcv', mmcv.__version__,
      'mmdet', mmdet.__version__, 'mmdet3d', mmdet3d.__version__)
EOF
touch "$env_dir/.bevscope-complete"
link_venv
log "done: $root/.venv -> $env_dir"
