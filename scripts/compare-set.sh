#!/usr/bin/env bash
# The compare set: twelve short runs whose sampled outputs a refactor must
# leave bitwise unchanged (docs/tests.md). Each run's CSVs (time series,
# profiles, modes, a box's grid) are hashed; the list of hashes is written to OUT/hashes.txt.
#
#   scripts/compare-set.sh OUT [BINARY]        # run the set, write OUT/hashes.txt
#   diff OLD/hashes.txt NEW/hashes.txt         # empty: bitwise the same
#
# BINARY defaults to target/release/granwgpu. The GPU run needs a Vulkan
# adapter (lavapipe will do); set COMPARE_GPU=0 to leave it out (eleven runs).
set -euo pipefail
out=${1:?usage: scripts/compare-set.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
[ -x "$bin" ] || { echo "compare-set: no binary at $bin: build it (cargo build --release) or name one" >&2; exit 2; }
[ -e "$out" ] && { echo "compare-set: $out exists: give a new folder" >&2; exit 2; }
mkdir -p "$out"
short_layers=(--set run.trajectories=4 --set 'run.equilibrate={steps=200}' --set 'run.sample={steps=400}')
short_box=(--set run.trajectories=2 --set 'run.equilibrate={steps=20}' --set 'run.sample={steps=40}')
run() {
  local name=$1; shift
  "$bin" run "$@" --out "$out/$name" >"$out/$name.log" 2>&1 || { echo "compare-set: run $name failed (see $out/$name.log)" >&2; exit 1; }
}
run paper-f64 scenes/paper-layers.toml "${short_layers[@]}" --set observe.profiles=true
run paper-f32 scenes/paper-layers.toml "${short_layers[@]}" --set dynamics.precision=f32
run paper-lie scenes/paper-layers.toml "${short_layers[@]}" --set dynamics.splitting=lie
run homogeneous scenes/homogeneous.toml --set 'run.sample={steps=2000}'
run haff scenes/haff-cooling.toml --set 'run.sample={steps=1000}'
run rough scenes/rough-hcs.toml --set 'run.sample={steps=1000}'
run white-noise scenes/white-noise.toml --set 'run.sample={steps=1000}'
for k in 0 1 2; do
  "$bin" run scenes/paper-layers.toml "${short_layers[@]}" --shard "$k/3" --out "$out/shard-$k" >"$out/shard-$k.log" 2>&1
done
"$bin" merge "$out/merged" "$out"/shard-{0,1,2} >"$out/merged.log" 2>&1
run box-f64 scenes/box-hcs.toml "${short_box[@]}" --set observe.modes=2
run box-f32 scenes/box-hcs.toml "${short_box[@]}" --set dynamics.precision=f32
run column scenes/box-column.toml "${short_box[@]}"
names=(paper-f64 paper-f32 paper-lie homogeneous haff rough white-noise merged box-f64 box-f32 column)
if [ "${COMPARE_GPU:-1}" != 0 ]; then
  run gpu-paper scenes/paper-layers.toml "${short_layers[@]}" --backend vulkan
  names+=(gpu-paper)
fi
: >"$out/hashes.txt"
for n in "${names[@]}"; do
  for f in timeseries.csv profiles.csv modes.csv grid.csv; do
    [ -f "$out/$n/$f" ] && echo "$(sha256sum <"$out/$n/$f" | cut -c1-16) $n/$f" >>"$out/hashes.txt"
  done
done
echo "compare-set: ${#names[@]} runs, $(wc -l <"$out/hashes.txt") files hashed in $out/hashes.txt"
