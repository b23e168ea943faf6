#!/usr/bin/env bash
# The suite's lint pass, inside its build: scripts/test.sh sets this as
# cargo's RUSTC_WORKSPACE_WRAPPER, so cargo runs it for every unit of a
# workspace crate (never for a dependency) as `lint-wrapper.sh RUSTC ARGS`.
#
# For each unit it runs clippy (`clippy-driver`, what `cargo clippy` runs)
# on the same arguments, metadata only and into a scratch folder, with
# `-D warnings`; then the real `rustc` with the arguments untouched, so the
# binaries are exactly what `cargo build --release` makes. Linting this way
# checks every crate against the dependencies the build compiles anyway:
# a separate `cargo clippy` would type-check every dependency a second time
# (6.5 of its 7 minutes on 2 cores).
#
# The configuration without the `opencv` feature (the README's build: the
# code behind `cfg(not(feature = "opencv"))`) is linted here too: a unit
# built with `feature="opencv"`, or one that uses a crate so linted, is
# linted a second time with that feature and the `opencv` crate removed,
# against the no-opencv metadata of those crates (camera-node, then
# system, then the binaries). Test and benchmark targets are linted in the
# configuration built only, as `cargo clippy --bins --examples` did.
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
mkdir -p "$scratch_all" "$scratch_bare"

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

lint_args "$scratch_all" "${args[@]}"
"$clippy" "$rustc" "${lint[@]}"

# The no-opencv configuration: drop the feature and the crate, and use the
# no-opencv metadata of every dependency that has one.
needs_bare=0 bare=()
for ((i = 0; i < ${#args[@]}; i++)); do
  a=${args[i]}
  if [ "$a" = "--cfg" ] && [ "${args[i + 1]}" = 'feature="opencv"' ]; then
    needs_bare=1
    i=$((i + 1))
    continue
  fi
  if [ "$a" = "--extern" ]; then
    dep=${args[i + 1]}
    i=$((i + 1))
    case $dep in
      opencv=*) continue ;;
    esac
    path=${dep#*=}
    file=$(basename "${path%.*}").rmeta
    if [ -f "$scratch_bare/$file" ]; then
      needs_bare=1
      bare+=(--extern "${dep%%=*}=$scratch_bare/$file")
    else
      bare+=(--extern "$dep")
    fi
    continue
  fi
  bare+=("$a")
done
case $src in
  "(test)" | */benches/*) needs_bare=0 ;;
esac
if ((needs_bare)); then
  # The no-opencv metadata first, for what the crates used depend on in turn.
  lint_args "$scratch_bare" -L "dependency=$scratch_bare" "${bare[@]}"
  "$clippy" "$rustc" "${lint[@]}"
fi

exec "$rustc" "$@"
