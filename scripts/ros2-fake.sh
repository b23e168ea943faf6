#!/usr/bin/env bash
# The real ROS 2 peers, for the ROS 2 test (tests/tests/ros2.rs) and the
# `[agent] driver = "ros2-fake"` demo (scenarios/fig5-ros2-fake.toml):
#   - target/release/ros2dds-bridge: upstream's zenoh-plugin-ros2dds in a
#     Zenoh runtime (tests/ros2dds-bridge, a project outside the workspace:
#     it builds CycloneDDS with CMake);
#   - target/release/ros2-fake-robot: ROS 2 robots' DDS layer written with
#     CycloneDDS's Python binding (tests/python/ros2_robot.py, in a venv
#     with the pinned `cyclonedds` wheel, which bundles CycloneDDS).
# Needs CMake, a C compiler, libclang and Python 3 with venv
# (scripts/test.sh's install step installs them on Debian/Ubuntu).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-$PWD/target}"
[ -x tests/python/.venv/bin/python ] || python3 -m venv tests/python/.venv
tests/python/.venv/bin/pip install --quiet --disable-pip-version-check \
  -r tests/python/requirements.txt
# No workspace crate: the lint wrapper has nothing to do with it. A target
# directory of its own (its dependencies' features differ from the
# workspace's anyway), so that it can build while the workspace builds
# without waiting on cargo's lock; the binary then beside the others.
env -u RUSTC_WORKSPACE_WRAPPER cargo build --release --locked \
  --manifest-path tests/ros2dds-bridge/Cargo.toml --target-dir "$target/ros2dds-bridge"
mkdir -p "$target/release"
cp "$target/ros2dds-bridge/release/ros2dds-bridge" "$target/release/ros2dds-bridge"
cat >"$target/release/ros2-fake-robot" <<WRAPPER
#!/bin/sh
# Written by scripts/ros2-fake.sh: the CycloneDDS robots in their venv.
exec "$PWD/tests/python/.venv/bin/python" "$PWD/tests/python/ros2_robot.py" "\$@"
WRAPPER
chmod +x "$target/release/ros2-fake-robot"
