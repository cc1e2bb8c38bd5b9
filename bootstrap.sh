#!/usr/bin/env bash
# Set up everything MSS needs on a fresh machine with Python 3.11, then run one job:
#   bash bootstrap.sh demo    # the main job: render the default scene, print timings
#   bash bootstrap.sh test    # the whole test suite (unit, Blender render, slow)
# Idempotent: a second run reuses the virtual environment and pip's wheel cache.
set -euo pipefail
cd "$(dirname "$0")"

job="${1:-}"
case "$job" in demo|test) ;; *) echo "usage: bash bootstrap.sh demo|test" >&2; exit 2 ;; esac

# System packages, installed only where missing:
# - the libraries the bpy wheel links against (X11 client libraries, EGL/Mesa for
#   Workbench and EEVEE without a display);
# - the toolchain the C++ client (mss_client/cpp) builds with; its tests run in CI;
# - a virtual X server, xwd (the lightest screenshot tool: x11-apps) and xdotool (types
#   keys into a window), so the GUI tools' window tests open real windows without a screen;
#   GLib, which the windowed OpenCV of the GUI tools links against.
system_packages=(libx11-6 libxrender1 libxfixes3 libxi6 libxkbcommon0 libxxf86vm1 libsm6 libice6
                 libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri
                 cmake g++ make pkg-config libzmq3-dev nlohmann-json3-dev
                 xvfb x11-apps xdotool libglib2.0-0)
missing=()
if command -v dpkg-query >/dev/null; then
  for p in "${system_packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
fi
if ((${#missing[@]})); then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "== installing system packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "== warning: missing system packages (install them as root): ${missing[*]}" >&2
  fi
fi

python=""
for candidate in python3.11 python3 python; do
  if command -v "$candidate" >/dev/null && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
    python="$candidate"; break
  fi
done
[ -n "$python" ] || { echo "MSS needs Python 3.11 (the bpy 5.0.1 wheel is built for CPython 3.11 only)" >&2; exit 1; }
# Debian's own python3.11 comes without ensurepip: venv needs python3.11-venv.
if ! "$python" -c 'import ensurepip' 2>/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "== installing python3.11-venv (this Python has no ensurepip)"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends python3.11-venv >/dev/null
  else
    echo "== $python has no ensurepip: install python3.11-venv as root" >&2; exit 1
  fi
fi

if [ ! -x .venv/bin/python ]; then
  echo "== creating .venv with $("$python" --version)"
  "$python" -m venv .venv
fi
echo "== installing mss with the server and dev extras (bpy is ~400 MB the first time; pip caches it)"
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[server,dev]"

case "$job" in
  demo)
    # A scene server in the background, a demo client in the foreground, then a clean stop.
    endpoint="tcp://127.0.0.1:${MSS_PORT:-5555}"
    scene="${MSS_SCENE:-city_day}"  # any of `mss scenes`; the test suite's small `test` scene is the quickest
    echo "== mss serve --scene $scene --bind $endpoint"
    .venv/bin/mss serve --scene "$scene" --bind "$endpoint" &
    server=$!
    trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null' EXIT
    .venv/bin/python examples/demo_client.py --connect "$endpoint" --out out/demo
    ;;
  test)
    # Every tier runs: unit tests, Blender render tests and the slow ones (EEVEE on CPU).
    # The GUI tools run from their own client environment: windowed OpenCV (the gui
    # extra) cannot share one with the server's headless OpenCV. The window tests use it.
    if [ ! -x .venv-gui/bin/python ]; then "$python" -m venv .venv-gui; fi
    .venv-gui/bin/python -m pip install -q --upgrade pip
    .venv-gui/bin/python -m pip install -q -e ".[gui]"
    # The Ray tests (tests/blender/test_ray_record.py) need the optional ray extra.
    .venv/bin/python -m pip install -q -e ".[server,dev,ray]"
    # TrackEval (the MOT round trip's HOTA) declares numpy 2, which bpy 5.0 cannot load;
    # it runs on numpy 1.26 (tests/test_dataset_tools.py), so it goes in without its pins.
    .venv/bin/python -m pip install -q --no-deps trackeval==1.3.0 tabulate
    .venv/bin/python -m pytest
    ;;
esac
