#!/usr/bin/env bash
# Lockstep beside its floor, in one run: the L-shape's 90 s flight as `demo` over MAVLink,
# as `demo --px4 dds`, and in one process (`sim`, the plant and the controllers without
# transport), alternated ROUNDS times so that a noisy machine slows all three alike.
# Prints one row per round and the ratios (#27's goals: DDS <= 1.5x MAVLink in wall time,
# MAVLink's flight loop <= 1.5x sim). Uses the release binary as built.
#
#   cargo build --release --workspace --all-features --bins && tools/bench_lockstep.sh [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
bin=target/release/scratchteam
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
scenario=sitl/scenarios/l_shape_fluctuation.toml

# Wall time of a command [s], its stdout and stderr in $out/log.
wall() {
  local t0 t1
  t0=$(date +%s.%N)
  "$@" >"$out/log" 2>&1
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }'
}
# The shim's stepping loop [s], from the demo's `flight loop:` line.
loop_s() { grep -o 'simulated in [0-9.]* s' "$out/log" | awk '{print $3}'; }

echo "lockstep, L-shape 90 s, $rounds round(s), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "| round | MAVLink wall / loop s | DDS wall / loop s | sim wall s | DDS/MAVLink wall | MAVLink loop/sim |"
echo "|---|---|---|---|---|---|"
for k in $(seq 1 "$rounds"); do
  mw=$(wall "$bin" demo --out "$out/mav"); ml=$(loop_s)
  dw=$(wall "$bin" demo --px4 dds --out "$out/dds"); dl=$(loop_s)
  sw=$(wall "$bin" sim "$scenario" --out "$out/sim")
  printf '| %d | %.2f / %.2f | %.2f / %.2f | %.2f | %.2f | %.2f |\n' "$k" "$mw" "$ml" "$dw" "$dl" "$sw" \
    "$(awk -v a="$dw" -v b="$mw" 'BEGIN { print a / b }')" \
    "$(awk -v a="$ml" -v b="$sw" 'BEGIN { print a / b }')"
done
echo "goals (#27): DDS/MAVLink wall <= 1.5; MAVLink loop/sim <= 1.5"
