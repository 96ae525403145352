#!/usr/bin/env python3
"""The tables of a GPU check: scripts/gpu-check.sh's bench.json as Markdown.

    python3 scripts/gpu-summary.py gpu-check/bench.json

One row per configuration (workload, trajectories, steps and sampling
cadence, kernel variants as the engine names them): the median rate of the
calls that ran it (with the range of their repeats), the rate over the
default variants' at the same workload, size and cadence, the traffic
model's bytes per particle-step and the effective bandwidth (with its
fraction of the card's peak where `bench` knows it), the share of the wall
time the stages kept the device busy, and each stage's time per step. Then
the GPU against the CPU engine on the same machine, workload by workload.
Standard library only, so that it runs where the check ran.
"""

import json
import statistics
import sys
from collections import OrderedDict


def variant(backend):
    """(device, variants): "NAME (Vulkan) [a, b]" -> ("NAME (Vulkan)", "a, b")."""
    if backend.endswith("]") and " [" in backend:
        device, rest = backend.split(" [", 1)
        return device, rest[:-1]
    return backend, "default"


def load(path):
    with open(path) as f:
        calls = json.load(f)
    # Each bench call wrote an array of results (one per workload).
    return [r for call in calls for r in (call if isinstance(call, list) else [call])]


def main(path):
    results = load(path)
    groups = OrderedDict()
    for r in results:
        device, var = variant(r["backend"])
        key = (r["workload"], device, r["trajectories"], r["steps_per_repeat"], r["sample_every"], var)
        groups.setdefault(key, []).append(r)
    default_rate = {}
    for (w, dev, t, k, every, var), rs in groups.items():
        if var == "default":
            default_rate[(w, dev, t, k, every)] = statistics.median(r["particle_steps_per_second"] for r in rs)

    print("| workload | device | T | steps (sample every) | variants | particle-steps/s | × default | B/particle-step | bandwidth | busy | ms/step by stage |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (w, dev, t, k, every, var), rs in groups.items():
        rate = statistics.median(r["particle_steps_per_second"] for r in rs)
        every_rate = [x for r in rs for x in r["particle_steps_per_second_all"]]
        spread = f"{rate:.3e} ({min(every_rate):.2e}–{max(every_rate):.2e}, {len(rs)} call{'s' * (len(rs) > 1)})"
        base = default_rate.get((w, dev, t, k, every))
        ratio = f"{rate / base:.2f}" if base and var != "default" else ""
        eff = [r["effective_bandwidth"] for r in rs if r.get("effective_bandwidth")]
        if eff:
            bw = statistics.median(eff)
            peak = rs[0].get("peak_bandwidth")
            bytes_ps = f"{bw / rate:.1f}"
            band = f"{bw / 1e9:.3g} GB/s" + (f" ({100 * bw / peak:.0f} % of peak)" if peak else "")
        else:
            bytes_ps, band = "", ""
        busy = [r["device_busy_fraction"] for r in rs if r.get("device_busy_fraction") is not None]
        busy = f"{100 * statistics.median(busy):.0f} %" if busy else ""
        stages = ", ".join(
            f"{s['stage']} {1e3 * statistics.median(x['seconds_per_step'] for r in rs for x in r['stages'] if x['stage'] == s['stage']):.3g}"
            for s in rs[0]["stages"]
        )
        print(f"| {w} | {dev} | {t} | {k} ({every}) | {var} | {spread} | {ratio} | {bytes_ps} | {band} | {busy} | {stages} |")

    cpu = {}
    for (w, dev, t, k, every, var), rs in groups.items():
        if dev == "cpu":
            cpu[w] = max(cpu.get(w, 0.0), statistics.median(r["particle_steps_per_second"] for r in rs))
    rows = []
    for (w, dev, t, k, every, var), rs in groups.items():
        if dev != "cpu" and var == "default" and w in cpu:
            rate = statistics.median(r["particle_steps_per_second"] for r in rs)
            rows.append(f"| {w} | {dev} | {t} | {every} | {rate:.3e} | {cpu[w]:.3e} | {rate / cpu[w]:.3g} |")
    if rows:
        print()
        print("| workload | device | T | sample every | GPU particle-steps/s (default variants) | CPU (all cores) | GPU / CPU |")
        print("|---|---|---|---|---|---|---|")
        print("\n".join(rows))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: gpu-summary.py BENCH_JSON (the bench.json that scripts/gpu-check.sh writes)")
    main(sys.argv[1])
