//! End-to-end reproduction on the `smoke` preset (α = 0.9, N̄_c = 20, three
//! stable sizes and one beyond L_c; about half a minute in release on two
//! cores): the fitted L_c lies within its own error bar or 10 % of theory,
//! the supercritical size is detected as unstable and kept out, every output
//! is written, a second call resumes from the finished sizes, and a damaged
//! size file is refused.

use granwgpu::reproduce::{self, FitShape, Options, Preset, SweepSpec};
use granwgpu::{Backend, theory};

#[test]
fn smoke_reproduction_finds_the_critical_length() {
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("reproduce-smoke");
    let _ = std::fs::remove_dir_all(&out);
    let spec = SweepSpec::preset(Preset::Smoke);
    let opts = Options {
        backend: Backend::Cpu,
        adapter: None,
        out: out.clone(),
        watch: None,
        interrupt: None,
        shards: 1,
        threads: 0,
    };
    let results = reproduce::reproduce(&spec, &opts).unwrap();
    let a = &results[0];
    let lc = theory::critical_length(0.9);

    let last = a.sizes.last().unwrap();
    assert!(last.ratio > 1.0 && last.unstable, "the size beyond L_c was not flagged: {last:?}");
    assert!(a.sizes[..a.sizes.len() - 1].iter().all(|s| s.stationary && !s.unstable));

    let ef = &a.energy_fit;
    let lc_e = ef.critical_length.expect("no energy fit");
    assert!(ef.ratios.iter().all(|r| *r < 1.0), "the fit used a supercritical size: {:?}", ef.ratios);
    assert_eq!(ef.ratios, vec![0.80, 0.88, 0.94], "the smoke window holds its three stable sizes");
    let d = (lc_e.mean - lc).abs();
    assert!(d <= lc_e.stderr.max(0.1 * lc), "L_c from <eps> = {lc_e} vs theory {lc:.3}");
    // The same for the fit of σ_E²: L_c within 3 of its error bars or 10 %
    // of theory (the smoke preset's N̄_c = 20 and short runs allow no less).
    let ff = &a.fluctuation_fit;
    let lc_f = ff.critical_length.expect("no fluctuation fit");
    eprintln!("L_c from <eps> {lc_e}, from sigma_E {lc_f}, theory {lc:.3}");
    let d = (lc_f.mean - lc).abs();
    assert!(lc_f.stderr > 0.0 && d <= (3.0 * lc_f.stderr).max(0.1 * lc), "L_c from sigma_E = {lc_f} vs theory {lc:.3}");
    let boot = ff.bootstrap.as_ref().unwrap();
    assert_eq!(boot.replicates, spec.bootstrap_replicates);

    for f in [
        "table1.md",
        "table1.json",
        "sweep.json",
        "figure1.svg",
        "figure1.png",
        "figure3.svg",
        "figure3.png",
        "alpha-0.900/sizes.csv",
        "alpha-0.900/analysis.json",
        "figure5.svg",
        "figure5.png",
        "alpha-0.900/figure5.png",
        "alpha-0.900/energy-pdf.csv",
        "alpha-0.900/energy-moments.csv",
        "alpha-0.900/figure5-moments.png",
        "alpha-0.900/figure5-moments.svg",
    ] {
        assert!(out.join(f).metadata().is_ok_and(|m| m.len() > 0), "missing {f}");
    }
    let table = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(table.contains("| 0.9 | 5.70 |") && table.contains("(5.71) [3 sizes"), "{table}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table1.json")).unwrap()).unwrap();
    assert_eq!(json[0]["critical_length_energy"]["sizes"], serde_json::json!([0.8, 0.88, 0.94]));
    assert!(json[0]["a_sigma_nx_lc_squared"]["flagged"].is_boolean());

    // Resume: everything is reused, and the analysis is the same.
    let t = std::time::Instant::now();
    let again = reproduce::reproduce(&spec, &opts).unwrap();
    assert!(t.elapsed().as_secs_f64() < 5.0, "resuming re-ran sizes");
    assert_eq!(again[0].energy_fit.critical_length.unwrap().mean, lc_e.mean, "resumed analysis differs");

    // Combined from its folder: the same Table 1, and the amplitude figure;
    // with a window and shape of its own the fits follow them (the smoke
    // window's three sizes are too few for the pole plus a constant, a named
    // failure; the whole mode fits them); an α in two folders is refused.
    let combined = out.with_extension("combined");
    let _ = std::fs::remove_dir_all(&combined);
    reproduce::sweep_combine(std::slice::from_ref(&out), &combined, None).unwrap();
    assert_eq!(std::fs::read_to_string(combined.join("table1.md")).unwrap(), table);
    assert!(combined.join("amplitudes.png").exists() && out.join("amplitudes.svg").exists());
    let choice = |shape| Some(reproduce::FitChoice { fit_from: 0.8, shape });
    let pc =
        reproduce::sweep_combine(std::slice::from_ref(&out), &combined, choice(FitShape::PolePlusConstant)).unwrap();
    assert!(
        pc[0].energy_fit.fit.is_none() && pc[0].energy_fit.flags[0].contains("too few sizes"),
        "{:?}",
        pc[0].energy_fit
    );
    let mode = reproduce::sweep_combine(std::slice::from_ref(&out), &combined, choice(FitShape::Mode)).unwrap();
    assert!(mode[0].energy_fit.fit.as_ref().is_some_and(|f| f.shape == FitShape::Mode && f.dof == 1));
    assert!(std::fs::read_to_string(combined.join("table1.md")).unwrap().contains("shear mode whole"));
    let e = reproduce::sweep_combine(&[out.clone(), out.clone()], &combined, None).unwrap_err();
    assert!(e.to_string().contains("alpha = 0.9 is in two of the folders"), "{e}");

    // A damaged size file is an error that names it, and is left as it is.
    let size = reproduce::size_path(&out, 0.9, a.sizes[0].ratio);
    let mut bytes = std::fs::read(&size).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x20;
    std::fs::write(&size, &bytes).unwrap();
    let e = format!("{:#}", reproduce::reproduce(&spec, &opts).unwrap_err());
    assert!(e.contains("size-") && e.contains("is damaged") && e.contains("delete it"), "{e}");
    assert_eq!(std::fs::read(&size).unwrap(), bytes);
}

/// A sweep split into shards (run here one after another) gives the same
/// size files and Table 1 as the unsharded sweep, stops at the unstable
/// size as it does, and an interrupted shard resumes from its checkpoint.
#[test]
fn sharded_sweep_equals_the_unsharded_one() {
    let root = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("reproduce-shards");
    let _ = std::fs::remove_dir_all(&root);
    let spec = SweepSpec { ratios: vec![0.8, 1.1, 1.2], trajectories: 5, ..SweepSpec::preset(Preset::Smoke) };
    let opts = |dir: &str, shards: u32| Options {
        backend: Backend::Cpu,
        adapter: None,
        out: root.join(dir),
        watch: None,
        interrupt: None,
        shards,
        threads: 0,
    };
    let whole = reproduce::reproduce(&spec, &opts("whole", 1)).unwrap();
    assert_eq!(whole[0].sizes.len(), 2, "the sweep stops at the first unstable size");

    // Shard 1/3 of the first size is interrupted at once, then resumed.
    let sharded = opts("sharded", 3);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let k = granwgpu::scene::Shard { index: 1, count: 3 };
    let part = reproduce::Part::Layered;
    let stopped = Options { interrupt: Some(stop), ..opts("sharded", 3) };
    assert!(reproduce::run_shard(&spec, 0.9, 0.8, part, k, &stopped).unwrap().is_none());
    let dir = reproduce::shard_dir(&sharded.out, 0.9, 0.8, part, k);
    assert!(granwgpu::checkpoint::path(&dir).exists());

    let split = reproduce::reproduce(&spec, &sharded).unwrap();
    assert!(!granwgpu::checkpoint::path(&dir).exists(), "the resumed shard's checkpoint was not removed");
    assert_eq!(split[0].sizes.len(), 2);
    let read = |d: &str, f: &str| std::fs::read_to_string(root.join(d).join(f)).unwrap();
    assert_eq!(read("whole", "table1.json"), read("sharded", "table1.json"));
    for r in ["0.800", "1.100"] {
        let size = |d: &str| {
            let text = read(d, &format!("alpha-0.900/size-{r}.json"));
            let mut j: serde_json::Value = serde_json::from_str(text.split_once('\n').unwrap().1).unwrap();
            j.as_object_mut().unwrap().remove("wall_seconds");
            j
        };
        assert_eq!(size("whole"), size("sharded"), "size {r}");
    }
    // The unstable size ran no reference, sharded or not.
    assert!(!root.join("sharded/alpha-0.900/size-1.100/reference").exists());
}
