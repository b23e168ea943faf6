#!/usr/bin/env bash
# The whole test suite, on a fresh Debian/Ubuntu machine with Rust:
# installs the system packages the tests need, checks formatting, the
# layering and lints, builds, then runs every test of the workspace.
# `.ci/run` calls exactly this. It ends with a table of the seconds each
# step took (each test binary apart), also when a step fails.
#
# One profile, `release`, for everything, and each dependency compiled
# once: the lint pass runs inside the build (scripts/lint-wrapper.sh, as
# cargo's RUSTC_WORKSPACE_WRAPPER: clippy on each workspace crate against
# the dependencies the build compiles anyway, in both configurations, with
# and without `opencv`), the process tests spawn the release binaries, and
# the binaries and the tests are built in one invocation. CONTRIBUTING.md
# has the budget.
set -euo pipefail
cd "$(dirname "$0")/.."

log_dir=$(mktemp -d "${TMPDIR:-/tmp}/rendezvous-test.XXXXXX")
started=$SECONDS
rows=()

# The timing table: every step so far, then each test binary (its time as
# cargo test reports it, named by package and target) and the total.
table() {
  local rc=$?
  echo
  echo "== time per step (seconds) =="
  local row
  for row in "${rows[@]}"; do
    printf '%-48s %8s\n' "${row%%|*}" "${row#*|}"
  done
  if [ -f "$log_dir/test.log" ]; then
    # `Running ... (target/release/deps/NAME-HASH)` or `Doc-tests NAME`,
    # then `test result: ...; finished in Xs`.
    awk -v names="$log_dir/names" '
      BEGIN { while ((getline line < names) > 0) { split(line, kv, "\t"); label[kv[1]] = kv[2] } }
      /^ *Running / { n = $NF; gsub(/[()]/, "", n); sub(/.*\//, "", n)
                      name = (n in label) ? label[n] : n }
      /^ *Doc-tests / { name = $2 " doc-tests" }
      /^test result:/ {
        t = $NF; sub(/s$/, "", t); printf "  %-46s %8.1f\n", name, t
        for (i = 2; i <= NF; i++) {
          if ($i ~ /^passed;?$/) passed += $(i - 1)
          if ($i ~ /^failed;?$/) failed += $(i - 1)
          if ($i ~ /^ignored;?$/) skipped += $(i - 1)
        }
      }
      END { if (passed + failed + skipped > 0) printf "%d passed, %d failed, %d skipped\n", passed, failed, skipped > "/dev/stderr" }
    ' "$log_dir/test.log" 2>"$log_dir/counts" || true
  fi
  printf '%-48s %8s\n' total "$((SECONDS - started))"
  if [ -s "$log_dir/counts" ]; then
    printf 'tests: %s\n' "$(cat "$log_dir/counts")"
  fi
  rm -rf "$log_dir"
  exit "$rc"
}
trap table EXIT

# step NAME COMMAND...: runs it and adds its seconds to the table. (A
# function run here runs without `set -e`: it returns its failures itself.)
step() {
  local name=$1 t0=$SECONDS rc=0 note=""
  shift
  echo "== $name: $*"
  "$@" || rc=$?
  if ((rc != 0)); then
    note=" (failed: exit $rc)"
  fi
  rows+=("$name|$((SECONDS - t0))$note")
  return "$rc"
}

# System packages the build and tests need besides Rust and a C toolchain:
# OpenCV 4.6 with its contrib modules (ArUco) and clang for the opencv
# crate's bindings; CMake for CycloneDDS (the real ROS 2 bridge's build,
# tests/ros2dds-bridge); Node.js and the npm packages of the real Foxglove
# client the view's tests run (tests/js); Python with venv for the
# CycloneDDS robot of the ROS 2 test (tests/python).
install() {
  local packages=(libopencv-dev libopencv-contrib-dev clang libclang-dev openssl cmake)
  local missing=() p sudo_cmd=""
  for p in "${packages[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  # Node.js for the real Foxglove client of the live view's tests.
  command -v node >/dev/null 2>&1 || missing+=(nodejs npm)
  # Python 3 with venv and pip (Debian splits them off).
  python3 -c 'import venv, ensurepip' >/dev/null 2>&1 || missing+=(python3 python3-venv)
  if ((${#missing[@]})); then
    [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
    $sudo_cmd apt-get update -q || return
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -q "${missing[@]}" || return
  fi
  # That client: @foxglove/ws-protocol and ws, as locked (tests/js).
  npm ci --prefix tests/js --no-audit --no-fund --loglevel=error
}

# The real ROS 2 peers the ROS 2 tests run: the real zenoh-bridge-ros2dds
# (upstream's plugin, tests/ros2dds-bridge, which builds CycloneDDS: a
# workspace member outside the default members, so built by the build step
# below, zenoh compiled once for it and the workspace) and the CycloneDDS
# robots in their venv (tests/python), both then in target/release:
# scripts/ros2-fake.sh, the robots only.
ros2_peers() {
  bash scripts/ros2-fake.sh --no-build
}

# The lint pass, the binaries the process tests spawn (tests/src/lib.rs),
# the ROS 2 bridge and every target (tests, benchmarks, examples) of every
# member (`--workspace`: the root's default members leave the bridge out),
# in one build. Building
# the tests with the binaries matters: a build that takes in
# dev-dependencies resolves some shared dependencies with more features
# (syn, bitflags, zerocopy, ahash, ...), and those change serde's and so
# nearly every crate's fingerprint, so binaries built without them (`--bins`
# alone) would be a second compilation of the whole tree. The test
# binaries' names for the table (executable, then package and target) come
# from cargo's own JSON messages.
build() {
  cargo build --release --workspace --all-features --locked --all-targets \
    --message-format=json-render-diagnostics >"$log_dir/build.json" || return
  sed -n 's|.*"manifest_path":"[^"]*/\([^/"]*\)/Cargo.toml".*"target":{"kind":\["\([^"]*\)"\][^}]*"name":"\([^"]*\)".*"executable":"[^"]*/\([^/"]*\)".*|\4\t\1 \2 \3|p' \
    "$log_dir/build.json" >"$log_dir/names"
}

# The tests, their output kept for the table; they build nothing more (the
# same wrapper, so the same fingerprints). The process tests (the
# `integration` binary of `tests`: every test that starts the system's
# processes) are most of the time, and their timed systems mostly wait on
# the clock: they use under half of two cores. So every other test binary
# runs beside them at the lowest priority (nice 19; the lockstep lane
# inside the process tests at nice 10): the scheduler serves the
# process tests first whenever they have work, and their timing bounds see
# the machine they would see alone. The doc-tests run after both. Inside
# the integration binary the lockstep and in-process systems run beside the
# timed ones the same way (`tests::lockstep_systems`).
run_tests() {
  local targets=() t rc=0 rc_unit=0 rc_doc=0 unit_pid
  # Every test target but the process tests, by name (cargo's JSON).
  while IFS= read -r t; do
    [ "$t" = integration ] || targets+=(--test "$t")
  done < <(awk -F'\t' '{ split($2, w, " "); if (w[2] == "test") print w[3] }' "$log_dir/names" | sort -u)
  local cargo_test=(cargo test --release --workspace --all-features --locked)
  # Lowest priority: the in-process studies (system's safety test, about
  # 200 s of CPU) must not take time from the process tests' timed systems.
  nice -n 19 "${cargo_test[@]}" --lib --bins "${targets[@]}" >"$log_dir/unit.log" 2>&1 &
  unit_pid=$!
  # Many threads: each test takes its lane's lock first (tests/src/lib.rs),
  # so with every test started, each lane always has its next one waiting.
  "${cargo_test[@]}" --test integration -- --test-threads 64 2>&1 |
    tee "$log_dir/integration.log" || rc=$?
  wait "$unit_pid" || rc_unit=$?
  echo "== the other test binaries (beside the process tests, nice 19)"
  cat "$log_dir/unit.log"
  "${cargo_test[@]}" --doc 2>&1 | tee "$log_dir/doc.log" || rc_doc=$?
  cat "$log_dir/unit.log" "$log_dir/integration.log" "$log_dir/doc.log" >"$log_dir/test.log"
  ((rc == 0 && rc_unit == 0 && rc_doc == 0))
}

step install install
step fmt cargo fmt --all -- --check
# Who may know what (ARCHITECTURE.md): the `cargo tree` rules.
step layering bash scripts/check-layers.sh
# Every crate and target linted with every feature, the configuration
# without `opencv` (the README's build), and the pure cores' libraries on
# their own (no default features: no zenoh, no tokio), inside the build.
export RUSTC_WORKSPACE_WRAPPER="$PWD/scripts/lint-wrapper.sh"
step "build + lint" build
step "ROS 2 peers" ros2_peers
step tests run_tests
