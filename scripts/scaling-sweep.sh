#!/usr/bin/env bash
# Throughput against N for the box and the column at 100 particles per cell,
# on one and two threads (docs/performance.md, "The CPU engine's traffic"):
#   scripts/scaling-sweep.sh OUT.csv [BINARY]
# Two threads: the box spreads its one trajectory's stages over both; the
# column runs two trajectories (one per thread). The largest size's peak
# resident memory comes from /usr/bin/time -v. Resumable: sizes already in
# OUT.csv are skipped. Takes about 15 minutes on the 2-core machine.
set -euo pipefail
out=${1:?usage: scripts/scaling-sweep.sh OUT.csv [BINARY]}
bin=${2:-target/release/granwgpu}
[ -s "$out" ] || echo "workload,threads,particles,trajectories,particle_steps_per_second,bytes_per_particle,peak_rss_kib" > "$out"
box=(5,5,4 10,10,10 20,20,25 50,50,40 100,100,100)
column=(100 1000 10000 100000 1000000)
for threads in 1 2; do
  for w in box3d column; do
    if [ "$w" = box3d ]; then sizes=("${box[@]}"); traj=1; else sizes=("${column[@]}"); traj=$threads; fi
    for cells in "${sizes[@]}"; do
      n=$(( $(echo "$cells" | tr ',' '*') * 100 ))
      grep -q "^$w,$threads,$n," "$out" && continue
      steps=(); [ "$n" -ge 100000000 ] && steps=(--steps 4 --repeats 1)
      [ "$n" -ge 10000000 ] && [ "$n" -lt 100000000 ] && steps=(--repeats 3)
      log=$(mktemp)
      if ! /usr/bin/time -v "$bin" bench --workload "$w" --threads "$threads" --trajectories "$traj" --cells "$cells" "${steps[@]}" --json 2> "$log" > "$log.json"; then
        echo "scaling-sweep: $w, $threads threads, N = $n failed:" >&2; grep -v "^\s" "$log" | tail -n 3 >&2
        rm -f "$log" "$log.json"; continue
      fi
      rss=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$log")
      python3 - "$log.json" "$w" "$threads" "$rss" >> "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))[0]
print(f'{sys.argv[2]},{sys.argv[3]},{d["particles"]},{d["trajectories"]},{d["particle_steps_per_second"]:.4e},{d["bytes_per_particle"]:.1f},{sys.argv[4]}')
PY
      tail -n 1 "$out"
      rm -f "$log" "$log.json"
    done
  done
done
