"""Times `granwgpu.run` against the command line on the paper scene (sampling
shortened to 300 collisions per particle), alternating, and checks that both
give the same observables: python scripts/python-overhead.py ROUNDS
(from the repository root, after pip install ./python and cargo build --release)."""
import subprocess, sys, time, tempfile, os
import granwgpu
SET = ["run.sample={collisions_per_particle=300}", "run.equilibrate={collisions_per_particle=50}"]
def py(d):
    s = granwgpu.Scene.load("scenes/paper-layers.toml")
    s.set("run.sample", {"collisions_per_particle": 300}).set("run.equilibrate", {"collisions_per_particle": 50})
    t = time.perf_counter(); r = granwgpu.run(s, out=d, progress=False); return time.perf_counter() - t, r
def cli(d):
    t = time.perf_counter()
    subprocess.run(["target/release/granwgpu", "run", "scenes/paper-layers.toml", "--quiet", "--out", d] + sum([["--set", x] for x in SET], []), check=True, capture_output=True)
    return time.perf_counter() - t
ratios = []
with tempfile.TemporaryDirectory() as tmp:
    for k in range(int(sys.argv[1])):
        c = cli(f"{tmp}/c{k}"); p, r = py(f"{tmp}/p{k}")
        same = r.observables == granwgpu.Results.load(f"{tmp}/c{k}").observables
        ratios.append(p / c); print(f"cli {c:.2f} s  python {p:.2f} s  ratio {p/c:.4f}  same observables {same}", flush=True)
ratios.sort(); print("median ratio", ratios[len(ratios)//2])
