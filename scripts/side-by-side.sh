#!/usr/bin/env bash
# Alternating throughput runs of granwgpu and another command, and their median ratio.
#   scripts/side-by-side.sh ROUNDS WORKLOAD "OTHER COMMAND" [granwgpu bench options...]
# OTHER COMMAND prints one JSON line with "particle_steps_per_second" (for
# SPARTA: a script running its serial build on the same gas, see
# docs/performance.md). With OTHER COMMAND "-" the bench options alternate
# with none instead: "- --threads 2" compares two threads with one.
# These machines vary from minute to minute: only the alternating medians mean much.
set -euo pipefail
rounds=$1; workload=$2; other=$3; shift 3
bin=${GRANWGPU:-target/release/granwgpu}
rate() { python3 -c "import json,sys; t=sys.stdin.read().strip(); t=t if t.startswith('[') else t.splitlines()[-1]; d=json.loads(t); d=d[0] if isinstance(d,list) else d; print(d['particle_steps_per_second'])"; }
ours=(); theirs=()
for _ in $(seq "$rounds"); do
  if [ "$other" = "-" ]; then
    a=$("$bin" bench --backend cpu --workload "$workload" --threads 1 --json | rate)
    b=$("$bin" bench --backend cpu --workload "$workload" "$@" --json | rate)
    theirs+=("$a"); ours+=("$b")
  else
    b=$("$bin" bench --backend cpu --workload "$workload" --threads 1 "$@" --json | rate)
    a=$(bash -c "$other" | rate)
    ours+=("$b"); theirs+=("$a")
  fi
  echo "granwgpu $b   other $a" >&2
done
python3 - "${ours[*]}" "${theirs[*]}" <<'PY'
import statistics as st, sys
o = [float(x) for x in sys.argv[1].split()]; t = [float(x) for x in sys.argv[2].split()]
r = [a / b for a, b in zip(o, t)]
print(f"granwgpu median {st.median(o):.3e} (range {min(o):.3e}-{max(o):.3e}); other median {st.median(t):.3e} (range {min(t):.3e}-{max(t):.3e})")
print(f"ratio of medians {st.median(o) / st.median(t):.2f}; median of the paired ratios {st.median(r):.2f} (range {min(r):.2f}-{max(r):.2f}), {len(r)} pairs")
PY
