#!/usr/bin/env bash
# The prepared device check (issue 3/7): build, GPU parity tests on the real
# adapter, then GPU and CPU throughput of the paper's scene with 1000
# trajectories. Results go to $OUT (or ./gpu-check) as text and JSON.
# Usage on a machine with a GPU: bash scripts/gpu-check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-gpu-check}"
mkdir -p "$out"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
cargo build --release 2>&1 | tail -2
./target/release/granwgpu devices | tee "$out/devices.txt"
# Parity on the hardware adapter (auto skips software ones; name it explicitly).
GRANWGPU_REQUIRE_GPU=1 cargo test --release --test gpu 2>&1 | tail -25 | tee "$out/gpu-tests.txt"
./target/release/granwgpu bench --backend auto --workload paper1000 --steps 200 --repeats 5 --json | tee "$out/bench-gpu-paper1000.json"
./target/release/granwgpu bench --backend auto --workload paper1000 --steps 200 --repeats 5 | tee "$out/bench-gpu-paper1000.txt"
./target/release/granwgpu bench --backend auto --workload column --workload homogeneous --steps 500 --repeats 5 | tee "$out/bench-gpu-other.txt"
./target/release/granwgpu bench --backend cpu --workload paper1000 --repeats 3 | tee "$out/bench-cpu-paper1000.txt"
