#!/usr/bin/env bash
# The cost of a mixture's single candidate stream (docs/performance.md,
# "The selection"): the collide stage's time per collision for four binary
# mixtures of 2 × 8 × 4000 spheres at α = 0.9 (homogeneous, steady
# representation, one thread), alternating ROUNDS times:
#   A  mass 4 : 1, equal diameters, half and half (the `mixture` workload's kind)
#   B  mass 4 : 1, diameters 2 : 1, 10 % big
#   C  mass 10 : 1, equal diameters, 10 % heavy
#   D  mass 4 : 1, diameters 2 : 1, half and half
# Prints each run's ns per collision in collide and overall.
#
#   scripts/mixture-selection.sh OUT [BINARY] [ROUNDS]     # ~30 s per round
set -euo pipefail
out=${1:?usage: scripts/mixture-selection.sh OUT [BINARY] [ROUNDS]}
bin=${2:-target/release/granwgpu}
rounds=${3:-4}
mkdir -p "$out"
scene() {
  cat <<TOML
version = 1
[system]
alpha = 0.9
[[species]]
name = "one"
mass = $1
diameter = $2
fraction = $3
[[species]]
name = "two"
mass = 1.0
diameter = 1.0
fraction = $4
[geometry]
kind = "homogeneous"
particles = 4000
[run]
trajectories = 8
equilibrate = { collisions_per_particle = 20 }
sample = { collisions_per_particle = 200 }
TOML
}
scene 4 1 0.5 0.5 >"$out/A.toml"
scene 4 2 0.1 0.9 >"$out/B.toml"
scene 10 1 0.1 0.9 >"$out/C.toml"
scene 4 2 0.5 0.5 >"$out/D.toml"
for r in $(seq "$rounds"); do
  for c in A B C D; do
    rm -rf "$out/$c-$r"
    "$bin" run "$out/$c.toml" --quiet --threads 1 --out "$out/$c-$r" >"$out/$c-$r.log" 2>&1
    python3 - "$out/$c-$r.log" "$c" <<'PY'
import re, sys
t = open(sys.argv[1]).read()
wall = float(re.search(r"([\d.]+) s wall", t).group(1))
rate = float(re.search(r"([\d.e+]+) collisions/s", t).group(1))
col = float(re.search(r"stage collide\s+([\d.]+) s", t).group(1))
print(sys.argv[2], f"{col / (wall * rate) * 1e9:.0f} ns per collision in collide, {1e9 / rate:.0f} overall")
PY
  done
done
