#!/usr/bin/env bash
# Redraws docs/figures from the committed gain files: the paper's fluctuation flights and the
# prototype mission in one process (`sim`), the L-shape over MAVLink (`demo`). The survival
# charts come from a sweep: pass the directories of `sweep` runs (or merged shards) as
# SWEEP_L=DIR SWEEP_R=DIR to redraw them too (a sweep takes minutes; see docs/robustness.md).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BIN:-target/release/scratchteam}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
fig=docs/figures
for shape in l_shape rectangle; do
  for c in vgassc pid; do
    "$bin" sim "sitl/scenarios/${shape}_fluctuation.toml" --controller "$c" --out "$out/$shape-$c" >/dev/null
    cp "$out/$shape-$c/position.png" "$fig/${shape}_fluctuation_$c.png"
  done
done
cp "$out/l_shape-vgassc/path3d.png" "$fig/l_shape_fluctuation_vgassc_path3d.png"
"$bin" sim sitl/scenarios/prototype_flight.toml --out "$out/prototype" >/dev/null
cp "$out/prototype/position.png" "$fig/prototype_flight_vgassc.png"
"$bin" demo --out "$out/demo" >/dev/null 2>&1
cp "$out/demo/position.png" "$fig/demo_l_shape_over_mavlink.png"
if [ -n "${SWEEP_L:-}" ]; then
  "$bin" sweep --merge "$SWEEP_L" --team l_shape --out "$out/sweep-l" >/dev/null
  cp "$out/sweep-l/survival.png" "$fig/survival_l_shape.png"
fi
if [ -n "${SWEEP_R:-}" ]; then
  "$bin" sweep --merge "$SWEEP_R" --team rectangle --out "$out/sweep-r" >/dev/null
  cp "$out/sweep-r/survival.png" "$fig/survival_rectangle.png"
fi
echo "figures redrawn in $fig"
