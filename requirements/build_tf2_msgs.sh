#!/usr/bin/env bash
# Build tf2_msgs (TFMessage, TF2Error) into a venv that has the ROS 2 Jazzy
# wheels but no tf2_msgs wheel (PyPI has none), so /tf can be published.
#   bash requirements/build_tf2_msgs.sh VENV
# Does nothing when `from tf2_msgs.msg import TFMessage` already works (a real
# ROS install, or a second call).  A plain CMake build with the rosidl
# generator wheels, no colcon; it installs into the venv, because the
# generated libraries carry no RPATH.  About 20-60 s on 2 cores.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$(cd "${1:?usage: build_tf2_msgs.sh VENV}" && pwd)"
py="$venv/bin/python"
if "$py" -c "from tf2_msgs.msg import TFMessage" 2>/dev/null; then
    exit 0
fi
echo "building tf2_msgs into $venv (PyPI has no wheel of it)"
"$py" -m pip install --quiet --disable-pip-version-check -r "$here/ros-msg-build.txt"
build="$venv/build/tf2_msgs"
rm -rf "$build"
mkdir -p "$build"
log="$build/build.log"
export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv"
if ! { cmake -S "$here/tf2_msgs" -B "$build" -DCMAKE_INSTALL_PREFIX="$venv" \
           -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF \
       && cmake --build "$build" -j "$(nproc)" \
       && cmake --install "$build"; } >"$log" 2>&1; then
    tail -n 40 "$log" >&2
    echo "build_tf2_msgs.sh: the tf2_msgs build failed; the whole log is $log" >&2
    exit 1
fi
"$py" -c "from tf2_msgs.msg import TFMessage" || {
    echo "build_tf2_msgs.sh: tf2_msgs was built but does not import; see $log" >&2
    exit 1
}
