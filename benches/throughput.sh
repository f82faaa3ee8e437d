#!/usr/bin/env bash
# Throughput of the sweep runner: the same 8-run grid with --jobs 1 and
# --jobs 2, measured in one session. Prints both wall times and the speed-up.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked --quiet
bin=target/release/unspool
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
wall() { # seconds of wall time of one full sweep
  local start end
  start=$(date +%s.%N)
  "$bin" run benches/throughput.toml --out "$out/$1" --progress never --jobs "$1" >/dev/null 2>&1
  end=$(date +%s.%N)
  awk -v a="$start" -v b="$end" 'BEGIN { printf "%.3f", b - a }'
}
one=$(wall 1)
two=$(wall 2)
awk -v a="$one" -v b="$two" 'BEGIN { printf "jobs 1: %.2f s\njobs 2: %.2f s\nspeed-up: %.2fx\n", a, b, a / b }'
