"""The Python package against the command line it shares its library with.

The command line binary is the repository's release build
(``target/release/granwgpu``, built by ``cargo test --release``), or
``$GRANWGPU_BIN``. Runs are small and seeded, so that Python and the command
line can be compared bit for bit.
"""

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import granwgpu
from granwgpu import theory

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("GRANWGPU_BIN", str(ROOT / "target" / "release" / "granwgpu"))
HOMOGENEOUS = ROOT / "scenes" / "homogeneous.toml"

LAYERED = """version = 1
name = "py-layered"
[system]
alpha = 0.9
[geometry]
kind = "layers"
length = 2.0
particles_per_cell = 20
[run]
trajectories = 3
seed = 7
equilibrate = { collisions_per_particle = 5 }
sample = { collisions_per_particle = 20 }
[observe]
modes = 1
"""


def cli(*args, check=True):
    return subprocess.run([BIN, *map(str, args)], capture_output=True, text=True, check=check)


def small_homogeneous():
    return granwgpu.Scene.load(HOMOGENEOUS).set("run.trajectories", 4)


def test_the_command_line_binary_is_there():
    assert Path(BIN).exists(), f"{BIN}: build it with cargo build --release (or set GRANWGPU_BIN)"


def test_scene_set_and_to_toml_round_trip():
    s = small_homogeneous().set("system.alpha", 0.8).set("dynamics.splitting", "lie")
    s.set("run.sample", {"collisions_per_particle": 50})
    text = s.to_toml()
    assert "alpha = 0.8" in text and 'splitting = "lie"' in text and "trajectories = 4" in text
    again = granwgpu.Scene.from_toml(text)
    assert again.to_toml() == text
    assert again.setup()["physics"]["alpha"] == 0.8
    assert s.name == "homogeneous"


def test_bad_scenes_raise_value_error_with_the_command_lines_message(tmp_path):
    bad = sorted((ROOT / "tests" / "scenes" / "bad").glob("*.toml"))
    assert len(bad) > 20
    for path in bad:
        c = cli("run", path, "--out", tmp_path / path.stem, "--quiet", check=False)
        assert c.returncode != 0, path
        lines = [x for x in c.stderr.splitlines() if "XDG_RUNTIME_DIR" not in x]
        k = next(i for i, x in enumerate(lines) if x.startswith("error: "))
        message = "\n".join(lines[k:]).removeprefix("error: ").strip()
        with pytest.raises(ValueError) as e:
            granwgpu.Scene.load(path).check()
        assert str(e.value) == message, path
    with pytest.raises(ValueError, match="unknown field `trajectoriez`"):
        small_homogeneous().set("run.trajectoriez", 3)
    with pytest.raises(TypeError):
        small_homogeneous().set("run.trajectories", object())


def test_a_run_from_python_is_bitwise_the_command_lines(tmp_path):
    s = small_homogeneous()
    py = granwgpu.run(s, out=tmp_path / "py", progress=False)
    cli("run", HOMOGENEOUS, "--set", "run.trajectories=4", "--out", tmp_path / "cli", "--quiet")
    cl = granwgpu.Results.load(tmp_path / "cli")
    assert py.observables and py.observables == cl.observables
    assert (tmp_path / "py" / "timeseries.csv").read_bytes() == (tmp_path / "cli" / "timeseries.csv").read_bytes()
    mean, err = py.observables["a2"]
    assert np.isfinite(mean) and err > 0
    assert py.timeseries["a2"].shape == py.timeseries["step"].shape and len(py.timeseries["step"]) > 10
    # Without `out`, the same numbers through a temporary folder.
    assert granwgpu.run(s, progress=False).observables == py.observables


def test_modes_and_profiles_are_numpy_arrays(tmp_path):
    s = granwgpu.Scene.from_toml(LAYERED).set("observe.profiles", True)
    r = granwgpu.run(s, out=tmp_path / "r", progress=False)
    assert r.modes["power"].shape == (1,) and r.modes["power_stderr"][0] > 0
    assert r.profiles["density"].shape == (50,)
    assert abs(r.profiles["density"].mean() - 1.0) < 0.05
    assert r.setup["domain"]["slabs"]["cells"] == 50


def test_ctrl_c_stops_a_run_and_keeps_what_was_sampled(tmp_path):
    s = small_homogeneous().set("run.sample", {"collisions_per_particle": 200000})
    timer = threading.Timer(1.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(granwgpu.Interrupted) as e:
            granwgpu.run(s, out=tmp_path / "r", progress=False)
    finally:
        timer.cancel()
    r = e.value.results
    assert isinstance(e.value, KeyboardInterrupt)
    assert r.interrupted and len(r.timeseries["step"]) > 0
    # The folder keeps a checkpoint to continue from.
    sim = granwgpu.Simulation.resume(tmp_path / "r")
    assert sim.step == r.summary["steps_done"]


def test_ctrl_c_stops_a_simulations_advance_at_a_sample():
    sim = granwgpu.Simulation(small_homogeneous().set("run.sample", {"collisions_per_particle": 200000}))
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.advance(10**9)
    finally:
        timer.cancel()
    # Stopped at a sample (the engine not an interval ahead), and it goes on.
    step = sim.step
    assert not sim.finished and step > 0 and sim.latest()["step"] == step
    sim.advance(2)
    assert sim.step > step and sim.latest()["step"] == sim.step


def test_a_gpu_simulation_advanced_in_pieces_is_bitwise_the_gpu_run():
    if not any("Vulkan" in d for d in granwgpu.devices()):
        pytest.skip("no Vulkan adapter")
    scene = granwgpu.Scene.from_toml(LAYERED)
    sim = granwgpu.Simulation(scene, backend="vulkan")
    while not sim.finished:
        sim.advance(6)
    ran = granwgpu.run(scene, backend="vulkan", progress=False)
    assert sim.results().observables == ran.observables


def test_theory_agrees_with_the_command_line():
    alphas = [0.8, 0.9, 0.95]
    rows = json.loads(cli("theory", *sum((["--alpha", a] for a in alphas), []), "--json").stdout)
    t = theory.table(np.array(alphas))
    for k in ["a2", "zeta_star", "collision_frequency", "eta_star", "critical_length", "a_epsilon", "a_sigma"]:
        assert list(t[k]) == [r[k] for r in rows], k
    assert theory.a2(0.9) == rows[1]["a2"]
    assert theory.critical_length(np.array([[0.8], [0.9]])).shape == (2, 1)
    doc = json.loads(cli("theory", "--alpha", 0.9, "--beta", 0.5, "--strength", 0.2, "--json").stdout)
    assert list(theory.rough(0.9, 0.5)["temperature_ratio"]) == [r["temperature_ratio"] for r in doc["rough"]]
    assert list(theory.white_noise(0.9, 0.2)["temperature"]) == [r["temperature"] for r in doc["white_noise"]]
    with pytest.raises(ValueError):
        theory.a2(1.5)


def test_disk_theory_agrees_with_the_command_line():
    rows = json.loads(cli("theory", "--alpha", 0.8, "--alpha", 0.9, "--dimension", 2, "--json").stdout)
    t = theory.table([0.8, 0.9], dimension=2)
    keys = ["a2", "zeta_star", "collision_frequency", "eta_star", "critical_length", "a_epsilon", "a_sigma"]
    for k in keys + ["a2_white_noise", "zeta_star_white_noise"]:
        assert list(t[k]) == [r[k] for r in rows], k
    assert theory.zeta_star(0.9, dimension=2) != theory.zeta_star(0.9)
    # The heated a2 of disks: 16(1 − α)(1 − 2α²)/(185 − 153α + 30α²(1 − α)).
    a = np.array([0.8, 0.9])
    want = 16 * (1 - a) * (1 - 2 * a * a) / (185 - 153 * a + 30 * a * a * (1 - a))
    assert np.allclose(t["a2_white_noise"], want, rtol=1e-13, atol=0)
    with pytest.raises(ValueError, match="give 2"):
        theory.a2(0.9, dimension=4)


def test_a_simulation_advanced_and_resumed_is_bitwise_the_run(tmp_path):
    whole = granwgpu.Simulation(granwgpu.Scene.from_toml(LAYERED))
    assert whole.latest() is None
    while not whole.finished:
        whole.advance(7)
    p = whole.particles()
    assert p["velocities"].shape == (3, 1000, 3) and p["positions"].shape == (3, 1000, 1)
    assert "spins" not in p
    assert np.all((p["positions"] >= 0) & (p["positions"] < 2.0))
    part = granwgpu.Simulation(granwgpu.Scene.from_toml(LAYERED)).advance(5)
    assert part.latest()["step"] == part.step
    part.checkpoint(tmp_path / "ck")
    resumed = granwgpu.Simulation.resume(tmp_path / "ck")
    assert resumed.step == part.step
    while not resumed.finished:
        resumed.advance(100)
    ran = granwgpu.run(granwgpu.Scene.from_toml(LAYERED), progress=False)
    assert whole.results().observables == resumed.results().observables == ran.observables


def test_merged_shards_are_bitwise_the_unsharded_run(tmp_path):
    for k in range(2):
        cli("run", HOMOGENEOUS, "--set", "run.trajectories=4", "--shard", f"{k}/2", "--out", tmp_path / f"s{k}", "--quiet")
    merged = granwgpu.merge(tmp_path / "merged", [tmp_path / "s0", tmp_path / "s1"])
    assert merged.observables == granwgpu.run(small_homogeneous(), progress=False).observables


def test_devices_and_a_missing_gpu():
    ds = granwgpu.devices()
    assert isinstance(ds, list) and all(isinstance(d, str) for d in ds)
    if not any("Metal" in d for d in ds):
        with pytest.raises(RuntimeError, match="--backend cpu"):
            granwgpu.run(small_homogeneous(), backend="metal", progress=False)
    with pytest.raises(ValueError, match="cpu"):
        granwgpu.run(small_homogeneous(), backend="quantum", progress=False)


def test_results_of_a_folder_without_a_run():
    with pytest.raises(ValueError, match="no summary.json"):
        granwgpu.Results.load(ROOT / "docs")


def test_to_pandas(tmp_path):
    pytest.importorskip("pandas")
    r = granwgpu.run(small_homogeneous(), out=tmp_path / "r", progress=False)
    frames = r.to_pandas()
    assert frames["observables"].loc["a2", "mean"] == r.observables["a2"][0]
    assert len(frames["timeseries"]) == len(r.timeseries["step"])


def test_the_quickstart_example_and_notebook_run(tmp_path):
    c = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py")], capture_output=True, text=True, cwd=tmp_path)
    assert c.returncode == 0, c.stderr
    assert "first-Sonine theory" in c.stdout
    # The notebook's code cells, run in order from the repository root.
    nb = json.loads((ROOT / "examples" / "quickstart.ipynb").read_text())
    code = [("".join(cell["source"])) for cell in nb["cells"] if cell["cell_type"] == "code"]
    assert len(code) >= 3
    here = os.getcwd()
    os.chdir(ROOT)
    try:
        env: dict = {}
        for block in code:
            exec(compile(block, "quickstart.ipynb", "exec"), env)
    finally:
        os.chdir(here)
    assert env["results"].observables["a2"] == granwgpu.run(small_homogeneous().set("run.trajectories", 8), progress=False).observables["a2"]


def test_a_box_gives_positions_and_grid_tables():
    s = granwgpu.Scene.from_toml(
        """version = 1
[system]
alpha = 0.9
[geometry]
kind = "box"
cells = [4, 4, 1]
lengths = [0.8, 0.8, 0.2]
particles_per_cell = 20
[run]
trajectories = 2
seed = 3
equilibrate = { collisions_per_particle = 2 }
sample = { collisions_per_particle = 10 }
[observe]
modes = 1
"""
    )
    sim = granwgpu.Simulation(s).advance(3)
    p = sim.particles()
    assert p["positions"].shape == (2, 320, 3)
    assert np.all(p["positions"][:, :, 2] < 0.2)
    while not sim.finished:
        sim.advance(50)
    r = sim.results()
    assert "flow_energy_fraction" in r.observables and len(r.grid["step"]) > 0
    assert set(r.grid_modes["kind"]) == {"density", "longitudinal", "transverse"}


def test_box_theory_agrees_with_the_command_line():
    rows = json.loads(cli("theory", "--alpha", 0.9, "--box", "8.54,8.54,0.2", "--cells", "42,42,1", "--json").stdout)
    assert theory.box([8.54, 8.54, 0.2], cells=[42, 42, 1], alpha=0.9) == rows
    cube = theory.box([2.0, 2.0, 2.0], particles=20000, alpha=[0.8, 0.9])
    assert [r["alpha"] for r in cube] == [0.8, 0.9] and cube[1]["cells"] == [10, 10, 10]
    with pytest.raises(ValueError, match="positive lengths"):
        theory.box([1.0, -2.0, 3.0])


def test_a_disk_simulation_from_python():
    s = granwgpu.Scene.load(ROOT / "scenes" / "disks-hcs.toml").set("run.trajectories", 2)
    s = s.set("geometry.particles", 300).set("run.sample", {"collisions_per_particle": 20})
    sim = granwgpu.Simulation(s).advance(2)
    v = sim.particles()["velocities"]
    assert v.shape == (2, 300, 2)
    assert abs(v.sum(axis=1)).max() < 1e-10
    while not sim.finished:
        sim.advance(100)
    mean, err = sim.results().observables["zeta_star"]
    assert abs(mean - theory.zeta_star(0.9, dimension=2)) < 5 * err + 0.01


def test_a_planar_disk_box_from_python():
    rows = json.loads(
        cli("theory", "--dimension", 2, "--alpha", 0.9, "--box", "12.4,12.4", "--cells", "40,40", "--json").stdout
    )
    assert theory.box([12.4, 12.4], cells=[40, 40], alpha=0.9, dimension=2) == rows
    assert rows[0]["dimension"] == 2 and len(rows[0]["axes"]) == 2
    with pytest.raises(ValueError, match="two lengths"):
        theory.box([1.0, 1.0, 1.0], dimension=2)
    s = granwgpu.Scene.load(ROOT / "scenes" / "disks-vortices.toml").set("run.trajectories", 2)
    s = s.set("geometry.cells", [6, 6]).set("geometry.lengths_over_lc", [0.3, 0.3]).set("run.sample", {"steps": 10})
    sim = granwgpu.Simulation(s).advance(1)
    p = sim.particles()
    assert p["velocities"].shape == (2, 720, 2) and p["positions"].shape == (2, 720, 2)


def test_mixture_theory_agrees_with_the_command_line():
    doc = json.loads(
        cli("theory", "--species", "heavy:4:1:0.5", "--species", "light:1:1:0.5", "--alpha", 0.9, "--json").stdout
    )
    assert theory.mixture([("heavy", 4, 1, 0.5), ("light", 1, 1, 0.5)], alpha=0.9) == doc
    assert doc["temperature_ratio"] > 1.1 and doc["converged"]
    pairs = {"a-a": 0.9, "a-b": 0.8, "b-b": 0.7}
    disks = theory.mixture([("a", 2, 1.5, 0.3), ("b", 1, 1, 0.7)], restitution=pairs, dimension=2)
    assert disks["dimension"] == 2 and disks["restitution"] == pairs
    with pytest.raises(ValueError, match="not 1"):
        theory.mixture([("a", 1, 1, 0.5), ("b", 1, 1, 0.4)], alpha=0.9)
    # Disks' white-noise temperature: the d = 2 balance, as the command line's.
    d2 = json.loads(cli("theory", "--dimension", 2, "--alpha", 0.8, "--strength", 0.3, "--json").stdout)
    assert theory.white_noise(0.8, 0.3, dimension=2)["temperature"][0] == d2["white_noise"][0]["temperature"]
    # The white-noise steady state: the heavy species colder, both theories.
    sp = ["--species", "heavy:4:1:0.5", "--species", "light:1:1:0.5", "--alpha", 0.8]
    doc = json.loads(cli("theory", *sp, "--strength", 0.3, "--particles", 1000, "--json").stdout)
    wn = theory.mixture([("heavy", 4, 1, 0.5), ("light", 1, 1, 0.5)], alpha=0.8, strength=0.3, particles=1000)
    assert wn == doc and wn["white_noise"]["particles"] == 1000
    w = wn["white_noise"]
    assert w["converged"] and w["temperature_ratio"] < 1 and w["first_sonine"]["temperature"] > 0
    assert "white_noise" not in theory.mixture([("heavy", 4, 1, 0.5), ("light", 1, 1, 0.5)], alpha=0.8)
    with pytest.raises(ValueError, match="elastic mixture"):
        theory.mixture([("a", 1, 1, 0.5), ("b", 2, 1, 0.5)], alpha=1.0, strength=0.3)


def test_shear_theory_agrees_with_the_command_line_and_a_sheared_run_reports_it():
    doc = json.loads(cli("theory", "--shear", "--alpha", 0.9, "--json").stdout)
    th = theory.shear(0.9)
    assert th["grad"] == doc[0] and th["bgk"] == doc[1]
    assert abs(th["grad"]["reduced_rate"] - 0.3587) < 1e-4
    with pytest.raises(ValueError, match="restitution"):
        theory.shear(1.5)
    s = granwgpu.Scene.load(ROOT / "scenes" / "shear-homogeneous.toml").set("run.trajectories", 2)
    r = granwgpu.run(s.set("geometry.particles", 300).set("run.sample", {"steps": 400}), progress=False)
    obs = r.observables
    assert abs(obs["pressure_xx"][0] + obs["pressure_yy"][0] + obs["pressure_zz"][0] - 3) < 1e-9
    assert obs["pressure_xy"][0] < 0 and "shear_energy_balance" in obs and "cumulant_y" in obs
    # The velocity marginals when asked: per axis a histogram of unit area
    # whose second moment is the stress (to the bins' width), beside the curves.
    small = s.set("geometry.particles", 300).set("run.sample", {"steps": 400})
    marginals = granwgpu.run(small.set("observe.velocity_pdf", True), progress=False)
    v = marginals.velocity_pdf
    for axis in "xyz":
        x, d = v["x"][v["axis"] == axis], v["density"][v["axis"] == axis]
        p = marginals.observables[f"pressure_{axis}{axis}"][0]
        assert len(x) == 120 and abs((d * 0.1).sum() - 1) < 1e-3
        assert abs((x * x * d * 0.1).sum() - p) < 0.02 and "gram_charlier" in v
    # Linear Grad's approach: the same numbers as the command line, and the steady state at its end.
    path = theory.shear_approach(0.9, 0.7194, 0.5, [0.0, 2.5, 200.0])
    doc = json.loads(cli("theory", "--shear", "--alpha", 0.9, "--rate", 0.7194, "--until", 2.5, "--points", 1, "--json").stdout)
    assert path[0]["temperature"] == 0.5 and path[1] == doc[1]
    assert abs(path[-1]["reduced_rate"] - th["grad"]["reduced_rate"]) < 1e-6
    with pytest.raises(ValueError, match="shear rate"):
        theory.shear_approach(0.9, -1.0, 0.5, [1.0])
    # The shipped Lees–Edwards box, shortened: the same observables and a closed stress trace.
    box = granwgpu.Scene.load(ROOT / "scenes" / "shear-box.toml").set("run.sample", {"steps": 300})
    obs = granwgpu.run(box.set("observe.fields_every", 0), progress=False).observables
    assert abs(obs["pressure_xx"][0] + obs["pressure_yy"][0] + obs["pressure_zz"][0] - 3) < 1e-9
    assert obs["pressure_xy"][0] < 0 and "flow_energy_fraction" in obs


def test_a_mixture_from_python_gives_species_and_physical_velocities():
    s = granwgpu.Scene.load(ROOT / "scenes" / "mixture-hcs.toml").set("run.trajectories", 2)
    s = s.set("geometry.particles", 400).set("run.sample", {"steps": 200})
    sim = granwgpu.Simulation(s).advance(50)
    p = sim.particles()
    assert p["species"].shape == (2, 400) and set(p["species"].ravel()) == {0, 1}
    v = p["velocities"]
    heavy = p["species"] == 0
    # m = 4 against 1 at similar temperatures: the heavy ones move about half as fast.
    ratio = (v[heavy] ** 2).mean() / (v[~heavy] ** 2).mean()
    assert 0.15 < ratio < 0.4, ratio


def test_a_layered_mixture_gives_its_species_rates_and_composition(tmp_path):
    s = granwgpu.Scene.load(ROOT / "scenes" / "mixture-hcs.toml").set("run.trajectories", 2)
    s = s.set("geometry.kind", "layers").set("geometry.length_over_lc", 0.4).set("geometry.layer_width", 0.25)
    s = s.set("observe.profiles", True).set("run.sample", {"collisions_per_particle": 20})
    r = granwgpu.run(s, out=tmp_path / "r", progress=False)
    assert list(r.species["name"]) == ["heavy", "light"]
    # Both species cool at the mixture's rate in the HCS (within 5 errors).
    z, e = r.species["cooling_rate"], r.species["cooling_rate_stderr"]
    assert abs(z[0] - z[1]) < 5 * np.hypot(e[0], e[1]), (z, e)
    c = r.composition
    assert len(c["layer"]) == len(r.profiles["layer"]) > 4
    assert np.allclose(c["x_heavy"] + c["x_light"], 1.0)


def test_the_usf_stability_model():
    """scripts/usf-stability.py (docs/method.md §13): its moment model has
    the Navier-Stokes modes of an elastic gas at rest (the script's own
    check), a steady base state, and at alpha = 0.5 the layering (y) modes
    not growing while the vorticity-direction (z) density mode grows below
    a critical length of tens of mean free paths."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("usf_stability", ROOT / "scripts" / "usf-stability.py")
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    m.check_elastic()
    r = m.analyse(0.5)
    assert r["y"]["max_rate"] < 1e-9 and "k_c" not in r["y"]
    assert 10 < r["z"]["critical_length_mfp"] < 20 and r["z"]["fastest_mode"]["n"] == 1.0
