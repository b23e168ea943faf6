#!/usr/bin/env bash
# The suite's lint pass, inside its build: scripts/test.sh sets this as
# cargo's RUSTC_WORKSPACE_WRAPPER, so cargo runs it for every unit of a
# workspace crate (never for a dependency) as `lint-wrapper.sh RUSTC ARGS`.
#
# For each unit it runs clippy (`clippy-driver`, what `cargo clippy` runs)
# on the same arguments, metadata only and into a scratch folder, with
# `-D warnings`, and the real `rustc` with the arguments untouched, so the
# binaries are exactly what `cargo build --release` makes; the lint runs
# no other unit waits for go beside rustc (below), and a lint failure fails
# the unit as a compile error would. Linting this way
# checks every crate against the dependencies the build compiles anyway:
# a separate `cargo clippy` would type-check every dependency a second time
# (6.5 of its 7 minutes on 2 cores).
#
# The configuration without the `opencv` feature (the README's build: the
# code behind `cfg(not(feature = "opencv"))`) is linted here too: a unit
# built with `feature="opencv"`, or one that uses a crate so linted, is
# linted a second time with that feature and the `opencv` crate removed,
# against the no-opencv metadata of those crates (camera-node, then
# system, then the binaries). And the libraries of the pure cores and of
# `system` are linted a third time on their own, with no default features
# (no `node`: no zenoh, no tokio), as the layering rules want them to
# build. Test and benchmark targets are linted in the configuration built
# only, as `cargo clippy --bins --examples` did.
set -euo pipefail

rustc=$1
shift
args=("$@")

# Not a crate's compilation (cargo's queries): rustc alone.
crate="" out="" src=""
for ((i = 0; i < ${#args[@]}; i++)); do
  case ${args[i]} in
    --crate-name) crate=${args[i + 1]} ;;
    --out-dir) out=${args[i + 1]} ;;
    --test) src="(test)" ;;
    *.rs) [ "$src" = "(test)" ] || src=${args[i]} ;;
  esac
done
if [ -z "$crate" ] || [ -z "$out" ]; then
  exec "$rustc" "$@"
fi

# clippy-driver of the toolchain cargo runs.
clippy=$(dirname "$rustc")/clippy-driver
[ -x "$clippy" ] || clippy=clippy-driver

scratch_all=$(dirname "$out")/lint/all
scratch_bare=$(dirname "$out")/lint/no-opencv
scratch_core=$(dirname "$out")/lint/no-default
mkdir -p "$scratch_all" "$scratch_bare" "$scratch_core"

# ARGS for a lint run into folder $1: metadata only, diagnostics only (no
# artifact notice, which cargo would take for the real unit's metadata).
lint_args() {
  local dir=$1 j
  shift
  local in=("$@")
  lint=()
  for ((j = 0; j < ${#in[@]}; j++)); do
    case ${in[j]} in
      --emit=*) lint+=(--emit=metadata) ;;
      --json=*) lint+=(--json=diagnostic-rendered-ansi) ;;
      --out-dir) lint+=(--out-dir "$dir"); j=$((j + 1)) ;;
      *) lint+=("${in[j]}") ;;
    esac
  done
  lint+=(-D warnings)
}

# Lint runs beside rustc: each into a file of its own, printed after
# rustc's diagnostics; a failure fails the unit (below).
tmp=$(mktemp -d "${TMPDIR:-/tmp}/lint-wrapper.XXXXXX")
beside=()
run_beside() {
  local f="$tmp/${#beside[@]}"
  ("$@") 2>"$f" &
  beside+=("$!:$f")
}

# Does anything link this unit's lint metadata? A library's no-opencv and
# no-default metadata (their folders below) are what its dependents'
# variants are linted against, and cargo starts a dependent as soon as
# rustc announces the library's own metadata: those two passes run before
# rustc. Every other lint run (the first pass of every unit, whose folder
# nothing reads, and every pass of a binary, test or benchmark) runs beside
# rustc, on the core the build's serial tail (system, then the binaries
# and the integration tests) leaves idle.
is_lib=0
[[ " ${args[*]} " == *" --crate-type lib "* ]] && is_lib=1

lint_all() {
  lint_args "$scratch_all" "${args[@]}"
  "$clippy" "$rustc" "${lint[@]}"
}
run_beside lint_all

# A variant of the unit's arguments for lint folder $1: the features
# `drop_feature` matches (a glob on `feature="..."`) and the crates named in
# `drop_crates` left out, and every dependency that has metadata in that
# folder taken from there. Sets `variant` (the arguments) and `changed`
# (1 when a feature or a crate was left out or a dependency redirected).
make_variant() {
  local dir=$1 i a dep path file name
  variant=()
  changed=0
  for ((i = 0; i < ${#args[@]}; i++)); do
    a=${args[i]}
    # shellcheck disable=SC2053 # drop_feature is a glob
    if [ "$a" = "--cfg" ] && [[ ${args[i + 1]} == $drop_feature ]]; then
      changed=1
      i=$((i + 1))
      continue
    fi
    if [ "$a" = "--extern" ]; then
      dep=${args[i + 1]}
      i=$((i + 1))
      name=${dep%%=*}
      if [[ " ${drop_crates[*]} " == *" $name "* ]]; then
        changed=1
        continue
      fi
      path=${dep#*=}
      file=$(basename "${path%.*}").rmeta
      if [ "$dep" != "$name" ] && [ -f "$dir/$file" ]; then
        changed=1
        variant+=(--extern "$name=$dir/$file")
      else
        variant+=(--extern "$dep")
      fi
      continue
    fi
    variant+=("$a")
  done
}

# The lint run of a variant into folder $1 (its metadata first, for what
# the crates used depend on in turn).
lint_variant() {
  lint_args "$1" -L "dependency=$1" "${variant[@]}"
  "$clippy" "$rustc" "${lint[@]}"
}

linted_as_built=1
case $src in
  "(test)" | */benches/*) linted_as_built=0 ;;
esac

# The no-opencv configuration (the README's build): the feature and the
# `opencv` crate left out, the no-opencv metadata of every dependency that
# has one. Test and benchmark targets: only as built.
if ((linted_as_built)); then
  drop_feature='feature="opencv"' drop_crates=(opencv)
  make_variant "$scratch_bare"
  if ((changed)); then
    if ((is_lib)); then
      lint_variant "$scratch_bare"
    else
      run_beside lint_variant "$scratch_bare"
    fi
  fi
fi

# The pure cores and the in-process system on their own (no default
# features: no `node`, so no zenoh and no tokio; ARCHITECTURE.md), their
# libraries only, as `cargo clippy --lib --no-default-features -p ...` of
# these crates would: every feature and every optional dependency of the
# crate's own manifest left out, the dependencies' no-default metadata
# used. (The dependencies outside the workspace keep the features the
# build unifies; `scripts/check-layers.sh` holds the dependency graph of
# this configuration with `cargo tree`.)
case $crate in
  protocol | sim_world | controller_node | camera_node | robot_agent | system | lab)
    if ((linted_as_built)) && [[ " ${args[*]} " == *" --crate-type lib "* ]]; then
      manifest=${CARGO_MANIFEST_DIR:-.}/Cargo.toml
      # The optional dependencies: `name = { ... optional = true ... }`.
      mapfile -t drop_crates < <(sed -n 's/^\([A-Za-z0-9_-]*\) *= *{.*optional *= *true.*/\1/p' "$manifest" | tr - _)
      drop_feature='feature=*'
      make_variant "$scratch_core"
      lint_variant "$scratch_core"
    fi
    ;;
esac

rc=0
"$rustc" "$@" || rc=$?
for entry in "${beside[@]}"; do
  if ! wait "${entry%%:*}"; then
    ((rc)) || rc=1
  fi
  cat "${entry#*:}" >&2
done
rm -rf "$tmp"
exit "$rc"
