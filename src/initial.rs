//! The initial state of a run, shared by both engines (the GPU engine
//! uploads it rounded to f32): per trajectory, d velocity components from
//! the scene's distribution at T0 (Maxwellian, or a shell of speed √(dT0)
//! with directions uniform on the sphere or circle) with the centre-of-mass
//! velocity removed, positions uniform in the domain for the axes it has,
//! rough spheres' spins Maxwellian at T_rot, all sorted by cell. Every
//! number comes from its own counter ([`crate::rng`] keyed by purpose,
//! trajectory and particle), so the state does not depend on threads.

use crate::dimension::Dimension;
use crate::domain::{Domain, Slabs};
use crate::rng::{self, Purpose, Sequence};
use crate::scene::{InitialDistribution, Setup};
use crate::state::{Counters, Particles, TrajectoryState};
use rayon::prelude::*;

/// The initial state of trajectory `index`: velocities (d components) from
/// the scene's distribution at T0 with the centre-of-mass velocity removed, positions
/// uniform in the domain, sorted into cells; rough spheres' spins Maxwellian
/// at T_rot (`initial_rotational_temperature`, default T0; each component of
/// variance T_rot/κ). The GPU engine uploads the same state (rounded to f32).
pub fn initial_state(s: &Setup, index: u32) -> TrajectoryState {
    let n = s.physics.particles as usize;
    let m = s.domain.cells() as usize;
    let d = s.physics.dimension;
    let mut p = Particles::at_rest_in(n, s.domain.dimensions(), d, s.physics.roughness.is_some());
    let sd = s.physics.initial_temperature.sqrt();
    // Particle i's velocity, position and spin, each from its own counter.
    let particle = |i: usize| -> ([f64; 3], [f64; 3], [f64; 3]) {
        let r = Sequence::new(s.execution.seed, Purpose::InitVelocity, 0, index, i as u32).block(0);
        let v = match s.physics.initial_distribution {
            InitialDistribution::Maxwellian => {
                let (a, b) = rng::normal_pair(r[0], r[1]);
                let (c, _) = if d == Dimension::Three { rng::normal_pair(r[2], r[3]) } else { (0.0, 0.0) };
                [a * sd, b * sd, c * sd]
            }
            // All speeds √(d T0), directions uniform on the sphere (circle).
            InitialDistribution::Shell if d == Dimension::Two => {
                let speed = (2.0 * s.physics.initial_temperature).sqrt();
                let (sp, cp) = (std::f64::consts::TAU * rng::u01(r[1])).sin_cos();
                [speed * cp, speed * sp, 0.0]
            }
            InitialDistribution::Shell => {
                let speed = (3.0 * s.physics.initial_temperature).sqrt();
                let ct = 2.0 * rng::u01(r[0]) - 1.0;
                let st = (1.0 - ct * ct).sqrt();
                let (sp, cp) = (std::f64::consts::TAU * rng::u01(r[1])).sin_cos();
                [speed * st * cp, speed * st * sp, speed * ct]
            }
        };
        let mut x = [0.0; 3];
        if s.domain.has_positions() {
            let u = Sequence::new(s.execution.seed, Purpose::InitPosition, 0, index, i as u32).block(0);
            x[0] = rng::u01(u[0]) * s.domain.length();
            if let Some(b) = s.domain.grid() {
                (x[1], x[2]) = (rng::u01(u[1]) * b.length[1], rng::u01(u[2]) * b.length[2]);
            }
        }
        let mut w = [0.0; 3];
        if let Some(r) = s.physics.roughness {
            let sd = (r.initial_rotational_temperature.unwrap_or(s.physics.initial_temperature) / r.inertia).sqrt();
            let q = Sequence::new(s.execution.seed, Purpose::InitSpin, 0, index, i as u32).block(0);
            let (a, b) = rng::normal_pair(q[0], q[1]);
            let (c, _) = rng::normal_pair(q[2], q[3]);
            w = [a * sd, b * sd, c * sd];
        }
        (v, x, w)
    };
    // In chunks over the rayon pool (the same numbers: each particle has
    // its own counters); a box of 10⁸ particles took 40 s on one thread.
    const CHUNK: usize = 1 << 14;
    let dims = s.domain.dimensions();
    let rough = s.physics.roughness.is_some();
    let mut chunks = Vec::with_capacity(n.div_ceil(CHUNK));
    {
        let Particles { x, y, z, vx, vy, vz, sx, sy, sz, .. } = &mut p;
        let mut arrays: [&mut [f64]; 9] = [vx, vy, vz, x, y, z, sx, sy, sz];
        for start in (0..n).step_by(CHUNK) {
            let len = CHUNK.min(n - start);
            let mut part: [&mut [f64]; 9] = Default::default();
            for (k, a) in arrays.iter_mut().enumerate() {
                let take = if a.is_empty() { 0 } else { len };
                let (head, tail) = std::mem::take(a).split_at_mut(take);
                (part[k], *a) = (head, tail);
            }
            chunks.push((start, part));
        }
    }
    chunks.into_par_iter().for_each(|(start, part)| {
        for j in 0..part[0].len() {
            let (v, x, w) = particle(start + j);
            for q in 0..3 {
                if q < d.count() {
                    part[q][j] = v[q];
                }
                if q < dims {
                    part[3 + q][j] = x[q];
                }
                if rough {
                    part[6 + q][j] = w[q];
                }
            }
        }
    });
    // A mixture's velocities are w = √m v: the unit-mass draws at T0 are
    // each species' Maxwellian at T0.
    let mut gmax = crate::scene::initial_gmax(s.physics.initial_temperature);
    match &s.physics.mixture {
        Some(mix) => {
            p.species = mix.assignment();
            p.recentre_mixture(&mix.sqrt_masses());
            gmax *= mix.gmax_scale(d);
        }
        None => {
            p.recentre();
        }
    }
    let (offsets, p) = sorted_by_cell(p, &s.domain);
    let energy = p.kinetic_energy();
    let rot_energy = s.physics.roughness.map_or(0.0, |r| r.rotational_energy(p.spin_square()));
    TrajectoryState {
        index,
        particles: p,
        offsets,
        gmax: vec![gmax; m],
        remainder: vec![0.0; m],
        energy,
        rot_energy,
        pending_half: false,
        counters: Counters::default(),
    }
}

/// The particles sorted by cell, stably (in index order within a cell),
/// and the cells' offsets: the order the engines' bin stages give a state
/// binned from a single cell. The cell of a position is the bin stages'
/// ⌊x/Δx⌋ per axis, clamped ([`crate::domain::Slabs::cell_of`]).
fn sorted_by_cell(p: Particles, domain: &Domain) -> (Vec<u32>, Particles) {
    let (n, m) = (p.len(), domain.cells() as usize);
    let mut cell: Vec<u32> = match domain {
        Domain::Single => return (vec![0, n as u32], p),
        Domain::Slabs(slabs) => {
            let inv = slabs.inv_width::<f64>();
            p.x.iter().map(|&x| Slabs::cell_of(x, inv, slabs.cells)).collect()
        }
        Domain::Box(grid) => {
            let inv = grid.inv_width::<f64>();
            let at = |v: &Vec<f64>, i: usize| v.get(i).copied().unwrap_or(0.0);
            (0..n).map(|i| grid.cell_of([p.x[i], p.y[i], at(&p.z, i)], inv)).collect()
        }
    };
    let mut offsets = vec![0u32; m + 1];
    for &c in &cell {
        offsets[c as usize + 1] += 1;
    }
    for l in 0..m {
        offsets[l + 1] += offsets[l];
    }
    // Each particle's cell turned into its destination (a 10⁸-particle box
    // holds no second index array).
    let mut cursor = offsets.clone();
    for c in cell.iter_mut() {
        let l = *c as usize;
        *c = cursor[l];
        cursor[l] += 1;
    }
    let dest = &cell;
    let permute = |v: &Vec<f64>| {
        let mut out = vec![0.0; v.len()];
        for (&j, &x) in dest.iter().zip(v) {
            out[j as usize] = x;
        }
        out
    };
    let Particles { x, y, z, vx, vy, vz, sx, sy, sz, species } = &p;
    let mut kinds = vec![0u8; species.len()];
    for (&j, &k) in dest.iter().zip(species) {
        kinds[j as usize] = k;
    }
    let sorted = Particles {
        x: permute(x),
        y: permute(y),
        z: permute(z),
        vx: permute(vx),
        vy: permute(vy),
        vz: permute(vz),
        sx: permute(sx),
        sy: permute(sy),
        sz: permute(sz),
        species: kinds,
    };
    (offsets, sorted)
}

/// The initial states of a run's trajectories (ensemble indices
/// `first_trajectory()` onwards), built in parallel on the current rayon pool.
pub fn initial_states(s: &Setup) -> Vec<TrajectoryState> {
    let first = s.first_trajectory();
    (0..s.execution.trajectories).into_par_iter().map(|j| initial_state(s, first + j)).collect()
}
