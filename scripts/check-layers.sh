#!/usr/bin/env bash
# The layering of ARCHITECTURE.md ("Invariants: who may know what"), held by
# `cargo tree`:
# - the node crates' cores (no default features) and `system` link neither
#   zenoh nor tokio;
# - sim-world knows no other node crate and not `system`;
# - the node crates do not know one another.
set -euo pipefail
cd "$(dirname "$0")/.."

fail=0
deps() { # crate, extra cargo-tree flags...
  local crate=$1
  shift
  cargo tree --locked -p "$crate" -e normal --prefix none "$@" | sed 's/ .*//' | sort -u
}
forbid() { # crate, what, list...
  local crate=$1 what=$2
  shift 2
  for banned in "$@"; do
    if grep -qx "$banned" <<<"$what"; then
      echo "layering: $crate depends on $banned" >&2
      fail=1
    fi
  done
}

for crate in protocol safety sim-world controller-node camera-node robot-agent; do
  forbid "$crate (no default features)" "$(deps "$crate" --no-default-features)" zenoh tokio
done
forbid system "$(deps system)" zenoh tokio
# The pure libraries above the nodes: the lab's credentials and the views.
forbid lab "$(deps lab)" zenoh tokio sim-world controller-node camera-node robot-agent system
forbid viewing "$(deps viewing)" zenoh tokio controller-node camera-node robot-agent system
forbid sim-world "$(deps sim-world)" controller-node camera-node robot-agent system
# The safety filter, shared by the controller and the agents: pure, no node.
forbid safety "$(deps safety)" zenoh tokio protocol sim-world controller-node camera-node robot-agent system
for crate in controller-node camera-node robot-agent; do
  others=()
  for o in controller-node camera-node robot-agent sim-world system; do
    [ "$o" = "$crate" ] || others+=("$o")
  done
  forbid "$crate" "$(deps "$crate")" "${others[@]}"
done
# That the pure cores and the in-process system also build and lint on
# their own, in this configuration, is checked inside the suite's build
# (scripts/lint-wrapper.sh, which scripts/test.sh sets as cargo's
# RUSTC_WORKSPACE_WRAPPER): the third lint pass of each of their libraries.
if ((fail)); then
  exit 1
fi
echo "layering holds"
