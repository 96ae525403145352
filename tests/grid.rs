//! A box's grid observables (docs/method.md §10): their exact elastic
//! values, the growth of the shear modes beyond L_c, the field snapshots as
//! VTK image data read back with an XML parser, and the pictures.

use granwgpu::snapshot::CellFields;
use granwgpu::{Backend, RunOptions, Scene, Simulation};
use std::path::Path;

fn scene(text: &str) -> Scene {
    Scene::parse(&format!("version = 1\n{text}"), Path::new("grid"), &[]).unwrap()
}

/// An elastic gas of independent particles: every mode power is at its
/// equipartition value (S_ρ = 1, S_b = T = 1/2), the flow holds 1/N̄_c of
/// the energy (each cell's mean flow carries 3T/2) and the cell density's
/// variance is (1 − 1/M)/N̄_c (multinomial occupancies); each within 5
/// standard errors.
#[test]
fn an_elastic_box_has_the_equipartition_values() {
    let sc = scene(
        "[system]\nalpha = 1.0\n[geometry]\nkind = \"box\"\ncells = [6, 6, 4]\nlengths = [1.2, 1.2, 0.8]\nparticles_per_cell = 20\n[run]\ntrajectories = 8\nseed = 5\nequilibrate = { steps = 100 }\nsample = { steps = 2000 }\n[observe]\nmodes = 2\n",
    );
    let o = Simulation::new(&sc, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap();
    let r = &o.results;
    assert_eq!(r.grid_modes.len(), 3 * 2 * 4, "3 axes x 2 harmonics x 4 fields");
    for m in &r.grid_modes {
        let want = m.theory_power.unwrap();
        assert!(m.power.z(want).abs() < 5.0, "{} {}: {} vs {want}", m.mode, m.field, m.power);
    }
    let (cells, per) = (144.0, 20.0);
    let flow = r.observables["flow_energy_fraction"];
    assert!(flow.z(1.0 / per).abs() < 5.0, "flow fraction {flow}");
    let var = r.observables["density_variance"];
    assert!(var.z((1.0 - 1.0 / cells) / per).abs() < 5.0, "density variance {var}");
}

/// A quasi-2D sheet at 1.5 L_c (α = 0.9): the in-plane shear modes grow
/// (rates more than 5 errors above zero, the theory's sign) and faster
/// than the longitudinal and density modes, which linear theory keeps at
/// or below zero growth there (the heat mode is marginal at 1.5 L_c).
#[test]
fn shear_modes_grow_in_a_sheet_beyond_the_critical_length() {
    let sc = scene(
        "[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [42, 42, 1]\nlengths = [8.54, 8.54, 0.2]\nparticles_per_cell = 10\n[run]\ntrajectories = 4\nseed = 3\nequilibrate = { steps = 1000 }\nsample = { steps = 2000 }\n[observe]\nevery = 25\nmodes = 1\n",
    );
    let o = Simulation::new(&sc, Backend::Cpu).unwrap().run(&RunOptions::default()).unwrap();
    let find =
        |mode: &str, field: &str| o.results.grid_modes.iter().find(|m| m.mode == mode && m.field == field).unwrap();
    for (mode, shear, along) in [("x1", "uy", "ux"), ("y1", "ux", "uy")] {
        let s = find(mode, shear);
        assert!(s.theory_growth_rate.unwrap() > 0.1);
        assert!(s.growth_rate.mean > 5.0 * s.growth_rate.stderr, "{mode} {shear}: {}", s.growth_rate);
        for f in [along, "density"] {
            let other = find(mode, f).growth_rate;
            assert!(other.mean < s.growth_rate.mean, "{mode} {f}: {other} against the shear mode's {}", s.growth_rate);
        }
    }
}

/// The snapshots' fields are written as VTK image data that an XML parser
/// reads back to the same numbers (shortest round-trip formatting), with
/// the grid's extent and spacing; the maps, the GIF and the mode figure
/// are written beside them.
#[test]
fn field_snapshots_are_vtk_image_data_and_pictures() {
    use quick_xml::Reader;
    use quick_xml::events::Event;
    let sc = scene(
        "[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [5, 4, 3]\nlengths = [1.0, 0.8, 0.6]\nparticles_per_cell = 10\n[run]\ntrajectories = 2\nseed = 9\nequilibrate = { steps = 50 }\nsample = { steps = 100 }\n[observe]\nmodes = 1\nfields_every = 5\n",
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut sim = Simulation::new(&sc, Backend::Cpu).unwrap();
    let o = sim.run(&RunOptions::default()).unwrap();
    let g = sim.observer().grid_rows().unwrap();
    assert_eq!(g.snapshots.len(), 4, "samples 0, 5, 10, 15 of 16 (the initial state, 5 equilibrating, 10 sampled)");
    granwgpu::report::write(&out, &sc, sim.setup(), &o, &sim.series(), Some(&g), &[]).unwrap();
    let grid = *sim.setup().domain.grid().unwrap();
    let last = g.snapshots.last().unwrap();
    let want = CellFields::new(&grid, &last.cells, sim.setup().physics.dimension);
    let text = std::fs::read_to_string(out.join(format!("fields/fields_{:08}.vti", last.step))).unwrap();

    let mut reader = Reader::from_str(&text);
    let (mut arrays, mut name, mut extent, mut spacing) = (Vec::new(), None, String::new(), String::new());
    loop {
        match reader.read_event().unwrap() {
            Event::Start(e) => {
                let attr =
                    |k: &str| e.attributes().flatten().find(|a| a.key.as_ref() == k).map(|a| a.value.to_string());
                match e.name().as_ref() {
                    "ImageData" => (extent, spacing) = (attr("WholeExtent").unwrap(), attr("Spacing").unwrap()),
                    "DataArray" => name = attr("Name"),
                    _ => {}
                }
            }
            Event::Text(t) => {
                if let Some(n) = name.take() {
                    let v: Vec<f64> = AsRef::<str>::as_ref(&t).split_whitespace().map(|x| x.parse().unwrap()).collect();
                    arrays.push((n, v));
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    assert_eq!(extent, "0 5 0 4 0 3");
    let sp: Vec<f64> = spacing.split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert_eq!(sp, grid.width.to_vec());
    let get = |n: &str| arrays.iter().find(|a| a.0 == n).map(|a| a.1.clone()).unwrap();
    assert_eq!(get("density"), want.density);
    assert_eq!(get("temperature"), want.temperature);
    assert_eq!(get("flow"), want.flow.iter().flatten().copied().collect::<Vec<_>>());
    assert_eq!(get("vorticity"), want.vorticity.iter().flatten().copied().collect::<Vec<_>>());
    let mean = want.density.iter().sum::<f64>() / 60.0;
    assert!((mean - 1.0).abs() < 1e-12);
    for f in ["grid.csv", "modes.png", "modes.svg", "fields/density.gif"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 100, "{f}");
    }
    for kind in ["density", "vorticity"] {
        for ext in ["png", "svg"] {
            let f = out.join(format!("fields/{kind}_{:08}.{ext}", last.step));
            assert!(std::fs::metadata(&f).unwrap().len() > 100, "{}", f.display());
        }
    }
}

/// Fields are a box's: other domains refuse observe.fields_every by name;
/// observe.modes beyond what the box's longest axis resolves is refused.
#[test]
fn grid_options_outside_a_box_are_refused() {
    let e = Scene::parse(
        "version = 1\n[system]\nalpha = 0.9\n[geometry]\nkind = \"layers\"\nlayer_width = 0.1\nlength = 2.0\nparticles_per_cell = 10\n[observe]\nfields_every = 5\n",
        Path::new("x"),
        &[],
    )
    .and_then(|s| s.resolve())
    .unwrap_err()
    .to_string();
    assert!(e.contains("observe.fields_every") && e.contains("box"), "{e}");
    let e = scene("[system]\nalpha = 0.9\n[geometry]\nkind = \"box\"\ncells = [6, 2, 1]\nlengths = [1.2, 0.4, 0.2]\nparticles_per_cell = 10\n[observe]\nmodes = 4\n")
        .resolve()
        .unwrap_err()
        .to_string();
    assert!(e.contains("observe.modes") && e.contains("modes <= 3"), "{e}");
}
