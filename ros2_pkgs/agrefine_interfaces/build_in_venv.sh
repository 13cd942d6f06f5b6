#!/usr/bin/env bash
# Build agrefine_interfaces (ament_cmake + rosidl) and install it into a venv that holds the
# ROS 2 Jazzy wheels and requirements-build.txt, as colcon would install it into its own prefix:
# the Python types in site-packages, the C/C++ libraries in VENV/lib (on the wheels'
# LD_LIBRARY_PATH), the .msg/.idl files and CMake configs in VENV/share/agrefine_interfaces,
# the ament index entries in VENV/share/ament_index. `./run setup` calls it.
#
#   build_in_venv.sh VENV [--force]
#
# Skipped (silently, exit 0) when VENV/.agrefine_interfaces holds the hash of this package's
# files and of the venv's installed distributions and the types are installed; --force builds
# anyway. The build runs in a new directory and replaces the previous install only once it
# succeeded (a failed configure or build leaves the venv as it was). Errors end with one line on
# stderr ("build_in_venv.sh: error: ...", after the build log's last lines if the build failed,
# naming the log), exit 1.
# No CMake file of the wheels is patched: AMENT_PREFIX_PATH and the wheels' include paths are
# handled by CMakeLists.txt (README.md, "Building from the PyPI wheels").
set -euo pipefail

PKG=$(cd "$(dirname "$0")" && pwd)
NAME=agrefine_interfaces
die() { echo "build_in_venv.sh: error: $*" >&2; exit 1; }

[ $# -ge 1 ] || die "usage: build_in_venv.sh VENV [--force]"
[ -d "$1" ] || die "$1: no such directory (the venv ./run setup creates)"
VENV=$(cd "$1" && pwd)
FORCE=${2:-}
[ -z "$FORCE" ] || [ "$FORCE" = --force ] || die "unknown option $FORCE (usage: build_in_venv.sh VENV [--force])"
PY=$VENV/bin/python
[ -x "$PY" ] || die "$VENV/bin/python missing: $VENV is not a venv"
sites=("$VENV"/lib/python3.*/site-packages)   # no interpreter start: the up-to-date check stays ~10 ms
[ ${#sites[@]} -eq 1 ] && [ -d "${sites[0]}" ] || die "$VENV: not one lib/python3.*/site-packages"
SITE=${sites[0]}
STAMP=$VENV/.$NAME
BUILD=$VENV/build/$NAME

# What the build depends on: this package's sources and the versions of everything installed.
want=$({ cat "$PKG/package.xml" "$PKG/CMakeLists.txt" "$PKG"/msg/*.msg "$PKG"/srv/*.srv "$0"
         ls -- "$SITE" | { grep -E '[.](dist|egg)-info$' || true; } | { grep -v "^$NAME-" || true; }; } \
       | sha256sum | cut -d' ' -f1)
if [ -z "$FORCE" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] \
        && [ -f "$SITE/$NAME/msg/__init__.py" ]; then
    exit 0
fi

# What a fresh machine may lack, named before anything is built.
for tool in cmake ninja; do
    [ -x "$VENV/bin/$tool" ] || die "$VENV/bin/$tool missing: install requirements-build.txt into $VENV"
done
[ -f "$VENV/share/rosidl_default_generators/cmake/rosidl_default_generatorsConfig.cmake" ] \
    || die "$VENV has no rosidl_default_generators: install requirements-build.txt into $VENV"
CC=${CC:-cc} CXX=${CXX:-c++}
command -v "$CC" >/dev/null 2>&1 || die "no C compiler '$CC' (Debian: apt-get install gcc)"
command -v "$CXX" >/dev/null 2>&1 || die "no C++ compiler '$CXX' (Debian: apt-get install g++)"
include=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
[ -f "$include/Python.h" ] || die "no Python.h in $include: Python's headers are needed (Debian: apt-get install python3-dev)"

echo "build_in_venv.sh: building $NAME into $VENV (rosidl: C, C++ and Python; about half a minute on 2 cores)" >&2
mkdir -p "$VENV/build"
NEW=$BUILD.new
LOG=$VENV/build/$NAME.log
rm -rf "$NEW"
# Only the venv: no sourced ROS install or other prefix may leak into the build.
export PATH="$VENV/bin:$PATH" CC CXX
unset AMENT_PREFIX_PATH CMAKE_PREFIX_PATH PYTHONPATH
failed() { rm -rf -- "$NEW"; tail -n 15 "$LOG" >&2; die "$1 of $NAME failed (its last lines above; the whole log: $LOG)"; }
SECONDS=0
cmake -S "$PKG" -B "$NEW" -G Ninja -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
    -DCMAKE_PREFIX_PATH="$VENV" -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$PY" > "$LOG" 2>&1 \
    || failed "cmake's configure step"
cmake --build "$NEW" -j "$(nproc)" >> "$LOG" 2>&1 || failed "the build"

# Replace the previous install: remove the files it installed (only those inside the venv), then install.
rm -f -- "$STAMP"
if [ -f "$BUILD/install_manifest.txt" ]; then
    while IFS= read -r f; do
        case "$f" in "$VENV"/*) rm -f -- "$f" ;; esac
    done < "$BUILD/install_manifest.txt"
fi
rm -rf -- "$SITE/$NAME" "$BUILD"
cmake --install "$NEW" >> "$LOG" 2>&1 || failed "cmake --install"
mv "$NEW" "$BUILD"
"$PY" -c "from $NAME.msg import SignedEnvelope" >> "$LOG" 2>&1 || failed "importing the installed types"
echo "$want" > "$STAMP"
echo "build_in_venv.sh: $NAME built and installed into $VENV in $SECONDS s" >&2
