#!/usr/bin/env bash
# The approach to steady uniform shear flow (docs/method.md §13): a gas
# sheared at a fixed rate a = 0.7194 from an isotropic Maxwellian at 4 T_s
# and at T_s/4 (T_s linear Grad's steady temperature), 16 trajectories of
# 2000, against linear Grad's moment equations integrated in time (`granwgpu
# theory --shear --rate A`) from the same θ0 = T0/T_s, each with its own
# T_s. Per run: the measured steady T (mean over t = 40–60) over Grad's;
# θ = T/T_s at reduced times
# t ν₀(T_s) = 2, 5, 10, 20 (measured ± error over the trajectories, Grad's);
# and the time to close 1 − 1/e of the initial gap in ln T, in units of
# 1/ν₀(T_s), measured and Grad's.
#
#   scripts/shear-approach.sh OUT [BINARY]     # ~10 s on 2 cores
set -euo pipefail
out=${1:?usage: scripts/shear-approach.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
mkdir -p "$out"
rate=0.7194
echo "| α | start | T_s / T_s(Grad) | θ at tν₀ = 2 | 5 | 10 | 20 | τ_e ν₀, measured | Grad |"
echo "|---|---|---|---|---|---|---|---|---|"
for a in 0.9 0.7; do
  ts=$("$bin" theory --shear --alpha $a --rate $rate --json | python3 -c 'import json,sys; print(json.load(sys.stdin)[-1]["temperature"])')
  for start in hot cold; do
    t0=$(python3 -c "print($ts * (4.0 if '$start' == 'hot' else 0.25))")
    tag="a$a-$start"
    "$bin" run scenes/shear-homogeneous.toml --quiet --out "$out/$tag" --set system.alpha=$a \
      --set system.initial_temperature=$t0 --set "dynamics.shear={rate=$rate}" \
      --set 'run.equilibrate={steps=0}' --set 'run.sample={time=60}' --set run.trajectories=16 >"$out/$tag.log" 2>&1
    # Grad from the same θ0: T0 × T_s(Grad)/T_s(measured).
    t0g=$(python3 - "$out/$tag/timeseries.csv" "$t0" "$ts" <<'PY'
import csv, sys
late = [float(r["temperature"]) for r in csv.DictReader(open(sys.argv[1])) if float(r["time"]) >= 40.0]
print(float(sys.argv[2]) * float(sys.argv[3]) / (sum(late) / len(late)))
PY
)
    "$bin" theory --shear --alpha $a --rate $rate --from-temperature "$t0g" --until 80 --points 8000 --json >"$out/$tag-grad.json"
    python3 - "$out/$tag/timeseries.csv" "$out/$tag-grad.json" "$a" "$start" "$ts" <<'PY'
import csv, json, math, sys
rows = [(float(r["time"]), float(r["temperature"]), float(r["temperature_stderr"])) for r in csv.DictReader(open(sys.argv[1]))]
grad = [(p["time"], p["temperature"], 0.0) for p in json.load(open(sys.argv[2]))]
alpha, start, ts_grad = sys.argv[3], sys.argv[4], float(sys.argv[5])
nu0 = lambda t: 3.2 * math.sqrt(math.pi * t)  # spheres, docs/method.md §13
late = [T for t, T, _ in rows if t >= 40.0]
ts_meas = sum(late) / len(late)
def theta(series, ts, s):
    t = s / nu0(ts)
    r = min(series, key=lambda r: abs(r[0] - t))
    return r[1] / ts, r[2] / ts
def tau_e(series, ts):
    g0 = math.log(series[0][1] / ts)
    for t, T, _ in series:
        if abs(math.log(T / ts)) <= abs(g0) / math.e:
            return t * nu0(ts)
    return float("nan")
cells = []
for s in (2, 5, 10, 20):
    (m, e), (g, _) = theta(rows, ts_meas, s), theta(grad, ts_grad, s)
    cells.append(f"{m:.3f} ± {e:.3f} ({g:.3f})")
print(f"| {alpha} | {start} (T0 = {rows[0][1] / ts_meas:.2f} T_s) | {ts_meas / ts_grad:.4f} | " + " | ".join(cells)
      + f" | {tau_e(rows, ts_meas):.2f} | {tau_e(grad, ts_grad):.2f} |")
PY
  done
done
