#!/usr/bin/env bash
# The whole test suite, on a fresh Debian/Ubuntu machine with Rust:
# installs the system packages the tests need, checks formatting and lints,
# then runs every test of the workspace. `.ci/run` calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."

# System packages the build and tests need besides Rust and a C toolchain:
# OpenCV 4.6 with its contrib modules (ArUco) and clang for the opencv
# crate's bindings.
packages=(libopencv-dev libopencv-contrib-dev clang libclang-dev openssl)
missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -q "${missing[@]}"
fi

cargo fmt --all -- --check
# Who may know what (ARCHITECTURE.md): cargo tree and the cores on their own.
bash scripts/check-layers.sh
# Lints with and without the OpenCV camera path (feature `opencv`).
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo clippy --workspace --all-targets --all-features --locked -- -D warnings
# The process tests spawn these release binaries (built once, here).
cargo build --release --bins --all-features --locked
cargo test --workspace --all-features --locked
