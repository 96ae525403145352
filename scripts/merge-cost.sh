#!/usr/bin/env bash
# The cost of `granwgpu merge`: 1000 trajectories in 100 shards
# (docs/cluster.md). The shards are small (N = 50, homogeneous) since
# merge time and memory depend on trajectories x samples, not on N.
#   scripts/merge-cost.sh [SAMPLES]   # default 2000 samples per trajectory
set -euo pipefail
cd "$(dirname "$0")/.."
samples="${1:-2000}"
bin=target/release/granwgpu
cargo build --release --quiet
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cat >"$work/scene.toml" <<TOML
version = 1
name = "merge-cost"
[system]
alpha = 0.9
[geometry]
kind = "homogeneous"
particles = 50
[run]
trajectories = 1000
seed = 1
equilibrate = { steps = 0 }
sample = { steps = $((samples * 10)) }
[observe]
every = 10
moments = true
TOML
for k in $(seq 0 99); do
  "$bin" run "$work/scene.toml" --quiet --threads 1 --shard "$k/100" --out "$work/shards/$k" >/dev/null 2>&1 &
  if (( (k + 1) % 2 == 0 )); then wait; fi
done
wait
du -sh "$work/shards" | awk '{print "shard folders: " $1}'
/usr/bin/time -f "merge: %e s wall, %M KiB peak memory" "$bin" merge "$work/merged" "$work"/shards/* | tail -1
