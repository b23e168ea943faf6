#!/usr/bin/env bash
# The real ROS 2 peers, for the ROS 2 test (tests/tests/ros2.rs) and the
# `[agent] driver = "ros2-fake"` demo (scenarios/fig5-ros2-fake.toml):
#   - target/release/ros2dds-bridge: upstream's zenoh-plugin-ros2dds in a
#     Zenoh runtime (tests/ros2dds-bridge, a workspace member outside the
#     default members: it builds CycloneDDS with CMake);
#   - target/release/ros2-fake-robot: ROS 2 robots' DDS layer written with
#     CycloneDDS's Python binding (tests/python/ros2_robot.py, in a venv
#     with the pinned `cyclonedds` wheel, which bundles CycloneDDS).
# Needs CMake, a C compiler, libclang and Python 3 with venv
# (scripts/test.sh's install step installs them on Debian/Ubuntu).
#
# `scripts/ros2-fake.sh --no-build`: the robots only, the bridge being
# built already (scripts/test.sh's one `--workspace` build builds it, with
# zenoh compiled once for the workspace and the bridge; a build of the
# bridge alone resolves zenoh's features for it alone, a second zenoh).
set -euo pipefail
cd "$(dirname "$0")/.."
build=1
case ${1:-} in
  --no-build) build=0 ;;
  "") ;;
  *) echo "usage: scripts/ros2-fake.sh [--no-build]" >&2; exit 2 ;;
esac
target="${CARGO_TARGET_DIR:-$PWD/target}"
[ -x tests/python/.venv/bin/python ] || python3 -m venv tests/python/.venv
tests/python/.venv/bin/pip install --quiet --disable-pip-version-check \
  -r tests/python/requirements.txt
if ((build)); then
  cargo build --release --locked -p ros2dds-bridge
fi
if [ ! -x "$target/release/ros2dds-bridge" ]; then
  echo "ros2-fake.sh: $target/release/ros2dds-bridge is not built (run without --no-build)" >&2
  exit 1
fi
cat >"$target/release/ros2-fake-robot" <<WRAPPER
#!/bin/sh
# Written by scripts/ros2-fake.sh: the CycloneDDS robots in their venv.
exec "$PWD/tests/python/.venv/bin/python" "$PWD/tests/python/ros2_robot.py" "\$@"
WRAPPER
chmod +x "$target/release/ros2-fake-robot"
