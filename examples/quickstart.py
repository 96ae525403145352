"""granwgpu from Python in a minute: the homogeneous cooling state of
inelastic hard spheres (alpha = 0.9) on the CPU engine, its a2 against time,
and the first-Sonine value it should reach.

    pip install ./python          # once, from the repository root
    python examples/quickstart.py

Writes quickstart-a2.png where matplotlib is installed.
"""

from pathlib import Path

import numpy as np

import granwgpu
from granwgpu import theory

root = Path(__file__).resolve().parents[1]
scene = granwgpu.Scene.load(root / "scenes" / "homogeneous.toml")
scene.set("run.trajectories", 8)

results = granwgpu.run(scene, progress=False)

a2, err = results.observables["a2"]
alpha = results.setup["physics"]["alpha"]
print(f"alpha = {alpha}: a2 = {a2:.5f} +- {err:.5f}; first-Sonine theory {theory.a2(alpha):.5f}")

ts = results.timeseries
sampled = ts["phase"] == "sample"
print(f"{len(ts['time'])} samples, the last {sampled.sum()} in the sampling window")
print(f"a2 over the window: {np.mean(ts['a2'][sampled]):.5f}")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("(matplotlib is not installed: no figure)")
else:
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(ts["time"], ts["a2"], lw=1, label="granwgpu, ensemble of 8")
    ax.axhline(theory.a2(alpha), color="k", ls="--", label="first Sonine")
    ax.set_xlabel("time s (mean free times)")
    ax.set_ylabel("a2")
    ax.legend()
    fig.tight_layout()
    fig.savefig("quickstart-a2.png", dpi=120)
    print("wrote quickstart-a2.png")
