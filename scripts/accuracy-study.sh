#!/usr/bin/env bash
# The accuracy study of docs/accuracy.md (layered scene at 0.9 L_c,
# alpha = 0.9, N = 12 800 fixed): about 35 minutes on 2 cores.
#   1. the homogeneous reference T_h(N) at dt = 0.01 (the paper's <eps> is
#      measured against it);
#   2. the layer width at fixed N (dt = 0.01), <eps> against that reference,
#      plus the two statistical knobs;
#   3. the time step on the layered scene (at dx = 0.16, where dt may reach
#      0.04 without particles skipping layers) and on the homogeneous cell:
#      <eps> = T/T_h - 1 takes the difference of their dt biases.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
B=target/release/granwgpu
OUT=${OUT:-out/accuracy}
HOM=(--set geometry.particles=12800 --set run.equilibrate.collisions_per_particle=300
     --set run.sample.collisions_per_particle=1000)
# A finished reference is kept (runs never overwrite results): remove $OUT to redo it.
[ -f "$OUT/reference/summary.json" ] ||
    $B run scenes/homogeneous.toml "${HOM[@]}" --set run.trajectories=96 --quiet --out "$OUT/reference"
$B cost scenes/accuracy-layers.toml --set "observe.reference=$PWD/$OUT/reference/summary.json" \
    --vary geometry.layer_width=0.04,0.08,0.16,0.32 --vary run.trajectories=8 \
    --vary run.sample.collisions_per_particle=250 \
    --observable epsilon --observable sigma_e2 --tolerance 5% --out "$OUT/layer-width"
$B cost scenes/accuracy-layers.toml --set geometry.layer_width=0.16 --set run.trajectories=64 \
    --vary dynamics.time_step=0.01,0.02,0.03,0.04 \
    --observable epsilon --observable sigma_e2 --observable temperature --out "$OUT/time-step-layers"
$B cost scenes/homogeneous.toml "${HOM[@]}" --set run.trajectories=64 \
    --vary dynamics.time_step=0.01,0.02,0.03,0.04 \
    --observable temperature --out "$OUT/time-step-homogeneous"
# 4. The cheapest settings found (dt = 0.01, dx = 0.04) at 5 % statistical
#    error: 320 trajectories of the layered scene against a 320-trajectory
#    reference (each contributes about 3.5 %); about 13 minutes.
[ -f "$OUT/grade-reference/summary.json" ] ||
    $B run scenes/homogeneous.toml "${HOM[@]}" --set run.trajectories=320 --quiet --out "$OUT/grade-reference"
[ -f "$OUT/grade-layers/summary.json" ] ||
    $B run scenes/accuracy-layers.toml --set run.trajectories=320 \
        --set "observe.reference=$PWD/$OUT/grade-reference/summary.json" --quiet --out "$OUT/grade-layers"
