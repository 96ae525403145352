//! The plain state of a run: the particles of one trajectory, the per-cell
//! NTC bookkeeping that carries from step to step, and the tallies the
//! observers read between samples. Both engines hold it (the CPU engine in
//! these structs, the GPU engine in buffers it converts from and to them),
//! and checkpoints store it. It names only [`Real`] and the [`Setup`] it is
//! validated against, so engine, GPU and checkpoint code can all use it
//! without depending on each other.

use crate::dimension::Dimension;
use crate::real::Real;
use crate::scene::Setup;
use serde::{Deserialize, Serialize};

/// Particle coordinates of one trajectory, structure of arrays. Positions
/// are stored for the dimensions the domain has
/// ([`crate::domain::Domain::dimensions`]): x, y, z in a box, x for slabs
/// (normal to x), none in a single homogeneous cell (the others empty).
/// Velocities have d components: hard disks (d = 2) store no v_z (an empty
/// `vz`), so their memory and traffic scale with d.
/// Rough spheres also carry their spin velocity s = (σ/2) ω (the velocity
/// of a point of the equator relative to the centre; rotational energy
/// κ s²/2, docs/method.md §8); smooth ones store none (empty vectors).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(bound = "R: Real")]
pub struct Particles<R: Real = f64> {
    pub x: Vec<R>,
    pub y: Vec<R>,
    pub z: Vec<R>,
    pub vx: Vec<R>,
    pub vy: Vec<R>,
    pub vz: Vec<R>,
    pub sx: Vec<R>,
    pub sy: Vec<R>,
    pub sz: Vec<R>,
    /// A mixture's species index per particle (empty for one component).
    /// A mixture's velocities are stored as w = √m v, so that Σw²/2 is the
    /// kinetic energy (docs/method.md §12).
    pub species: Vec<u8>,
}

impl<R: Real> Particles<R> {
    /// N spheres at rest at the origin, with `dimensions` position
    /// components (0, 1 or 3) and, for rough spheres, spins (all zero).
    pub fn at_rest(n: usize, dimensions: usize, rough: bool) -> Self {
        Self::at_rest_in(n, dimensions, Dimension::Three, rough)
    }
    /// N particles of dimension d at rest at the origin (d velocity
    /// components), with `dimensions` position components.
    pub fn at_rest_in(n: usize, dimensions: usize, d: Dimension, rough: bool) -> Self {
        let z = |on: bool| if on { vec![R::ZERO; n] } else { Vec::new() };
        Particles {
            x: z(dimensions > 0),
            y: z(dimensions > 1),
            z: z(dimensions > 2),
            vx: z(true),
            vy: z(true),
            vz: z(d == Dimension::Three),
            sx: z(rough),
            sy: z(rough),
            sz: z(rough),
            species: Vec::new(),
        }
    }
    /// An array of the same shape (positions, spins), at rest.
    pub fn same_shape(&self) -> Self {
        let mut p = Self::at_rest_in(self.len(), self.dimensions(), self.velocity_dimension(), self.is_rough());
        p.species = self.species.clone();
        p
    }
    /// d: the velocity components stored (disks store no v_z).
    pub fn velocity_dimension(&self) -> Dimension {
        if self.vz.len() == self.vx.len() { Dimension::Three } else { Dimension::Two }
    }
    /// Particle i's velocity in f64, v_z = 0 for disks.
    #[inline(always)]
    pub fn velocity(&self, i: usize) -> [f64; 3] {
        [self.vx[i].f64(), self.vy[i].f64(), self.vz.get(i).map_or(0.0, |z| z.f64())]
    }
    /// The position components stored (0, 1 or 3).
    pub fn dimensions(&self) -> usize {
        [&self.x, &self.y, &self.z].iter().filter(|v| !v.is_empty()).count()
    }
    /// Whether spins are stored (rough spheres).
    pub fn is_rough(&self) -> bool {
        !self.sx.is_empty()
    }
    /// Σ s² (the rotational energy is κ/2 times this), accumulated in f64.
    pub fn spin_square(&self) -> f64 {
        (0..self.sx.len())
            .map(|i| {
                let (a, b, c) = (self.sx[i].f64(), self.sy[i].f64(), self.sz[i].f64());
                a * a + b * b + c * c
            })
            .sum()
    }
    pub fn len(&self) -> usize {
        self.vx.len()
    }
    pub fn is_empty(&self) -> bool {
        self.vx.is_empty()
    }
    /// Σ w²/2, accumulated in f64.
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.len())
            .map(|i| {
                let [a, b, c] = self.velocity(i);
                0.5 * (a * a + b * b + c * c)
            })
            .sum()
    }
    /// Removes the centre-of-mass velocity W = P/N from every velocity
    /// (docs/method.md §3; the `recentre` stage and the initial state);
    /// returns the kinetic energy removed, |P|²/(2N).
    pub fn recentre(&mut self) -> f64 {
        match self.velocity_dimension() {
            Dimension::Three => self.recentre_in::<3>(),
            Dimension::Two => self.recentre_in::<2>(),
        }
    }

    /// A mixture's [`Particles::recentre`]: with the stored w = √m v,
    /// removes V = Σ m v/Σ m from every v (w −= √m_k V, `sqrt_mass[k]` =
    /// √m_k); returns the kinetic energy removed, |P|²/(2M).
    pub fn recentre_mixture(&mut self, sqrt_mass: &[f64]) -> f64 {
        let n = self.len();
        let d3 = self.velocity_dimension() == Dimension::Three;
        let (mut p, mut mass) = ([0.0f64; 3], 0.0);
        for i in 0..n {
            let r = sqrt_mass[self.species[i] as usize];
            let v = self.velocity(i);
            (0..3).for_each(|c| p[c] += r * v[c]);
            mass += r * r;
        }
        let w = p.map(|q| q / mass);
        for i in 0..n {
            let r = sqrt_mass[self.species[i] as usize];
            self.vx[i] -= R::of(r * w[0]);
            self.vy[i] -= R::of(r * w[1]);
            if d3 {
                self.vz[i] -= R::of(r * w[2]);
            }
        }
        0.5 * mass * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    }

    /// [`Particles::recentre`] for D velocity components (compiled per D:
    /// spheres run the loop they always did).
    fn recentre_in<const D: usize>(&mut self) -> f64 {
        let n = self.vx.len();
        let nz = if D == 3 { n } else { 0 };
        let (vx, vy, vz) = (&mut self.vx[..n], &mut self.vy[..n], &mut self.vz[..nz]);
        // The three sums in one pass: three independent chains of additions,
        // each in particle order (the bits of three separate sums, a third of
        // their latency-bound time).
        let mut sum = [-0.0f64; 3];
        for i in 0..n {
            sum[0] += vx[i].f64();
            sum[1] += vy[i].f64();
            if D == 3 {
                sum[2] += vz[i].f64();
            }
        }
        let mut removed = 0.0;
        // Disks: vz is empty, its sum −0 and nothing is subtracted.
        for (v, s) in [vx, vy, vz].into_iter().zip(sum) {
            let w = s / n as f64;
            let wr = R::of(w);
            v.iter_mut().for_each(|x| *x -= wr);
            removed += 0.5 * n as f64 * w * w;
        }
        removed
    }

    /// The same values in another precision (rounded when narrowing).
    pub fn convert<S: Real>(&self) -> Particles<S> {
        let c = |v: &Vec<R>| v.iter().map(|x| S::of(x.f64())).collect();
        Particles {
            x: c(&self.x),
            y: c(&self.y),
            z: c(&self.z),
            vx: c(&self.vx),
            vy: c(&self.vy),
            vz: c(&self.vz),
            sx: c(&self.sx),
            sy: c(&self.sy),
            sz: c(&self.sz),
            species: self.species.clone(),
        }
    }
}

/// Per-trajectory tallies since the previous sample.
///
/// With E the kinetic energy at the midpoint of each step's collide stage
/// (E_before − loss/2: the gas cools during the stage, and referring the rates
/// to the energy before it biases them by O(ζΔs)), T = 2E/(3N) and v_T = √(2T):
/// - cooling rate ζ = Σ loss / Σ E Δs,
/// - reduced cooling rate ζ* = ζ/v_T = Σ loss / Σ E v_T Δs,
/// - reduced collision frequency ν* = 2 Σ collisions / (N Σ v_T Δs).
///
/// The rule itself is [`crate::plan::collide_tally`], used by both engines.
///
/// A mixture also tallies its collisions per pair class and each species'
/// kinetic-energy change in them (docs/method.md §12): species k's cooling
/// rate is ζ_k = −Σ ΔE_k / Σ E_k Δs, and Σ_k ΔE_k = −loss.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Accepted collisions.
    pub collisions: u64,
    /// Translational kinetic energy lost in collisions (Σ (1 − α²)(g·σ̂)²/4
    /// for smooth spheres).
    pub loss: f64,
    /// Rough spheres: rotational energy lost in collisions (negative where
    /// the collisions feed rotation); 0 for smooth ones.
    pub rot_loss: f64,
    /// Rough spheres: Σ E_rot Δs, E_rot at each collide stage's midpoint.
    pub rot_energy_time: f64,
    /// Σ E Δs over the steps.
    pub energy_time: f64,
    /// Σ E v_T Δs.
    pub energy_speed_time: f64,
    /// Σ v_T Δs.
    pub speed_time: f64,
    /// Candidates whose |g| exceeded the cell's running g_max (which was raised).
    pub gmax_raises: u64,
    /// Particles that moved by more than one cell in one step.
    pub multi_layer_crossings: u64,
    /// A mixture's accepted collisions of species k with l, K × K row-major,
    /// counted at (k, l) with k ≤ l (empty for one component).
    pub pair_collisions: Vec<u64>,
    /// A mixture's Σ ΔE_k: the change of species k's kinetic energy Σ w²/2
    /// in collisions (empty for one component).
    pub species_energy: Vec<f64>,
}

impl Counters {
    pub fn add(&mut self, o: &Counters) {
        self.collisions += o.collisions;
        self.loss += o.loss;
        self.rot_loss += o.rot_loss;
        self.rot_energy_time += o.rot_energy_time;
        self.energy_time += o.energy_time;
        self.energy_speed_time += o.energy_speed_time;
        self.speed_time += o.speed_time;
        self.gmax_raises += o.gmax_raises;
        self.multi_layer_crossings += o.multi_layer_crossings;
        add_into(&mut self.pair_collisions, &o.pair_collisions);
        add_into(&mut self.species_energy, &o.species_energy);
    }
}

/// a += b element by element, `a` grown to `b`'s length.
fn add_into<T: Copy + Default + std::ops::AddAssign>(a: &mut Vec<T>, b: &[T]) {
    if a.len() < b.len() {
        a.resize(b.len(), T::default());
    }
    for (x, y) in a.iter_mut().zip(b) {
        *x += *y;
    }
}

/// The state of one trajectory, in precision R (f64 for checkpoints and the
/// GPU's uploads), at a sample time or between steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "R: Real")]
pub struct TrajectoryState<R: Real = f64> {
    pub index: u32,
    /// Sorted by cell: cell l holds particles offsets[l]..offsets[l+1].
    pub particles: Particles<R>,
    pub offsets: Vec<u32>,
    /// Running upper bound of |g| per cell.
    pub gmax: Vec<R>,
    /// Fractional NTC candidates carried to the next step, per cell.
    pub remainder: Vec<R>,
    /// Kinetic energy, tracked through the step (exact at each sample).
    pub energy: f64,
    /// Rotational energy κ Σ s²/2, tracked likewise (0 for smooth spheres).
    pub rot_energy: f64,
    /// Strang splitting: the second half stream of the last step is pending.
    pub pending_half: bool,
    pub counters: Counters,
}

impl<R: Real> TrajectoryState<R> {
    /// The same state in another precision (rounded when narrowing).
    pub fn convert<S: Real>(&self) -> TrajectoryState<S> {
        TrajectoryState {
            index: self.index,
            particles: self.particles.convert(),
            offsets: self.offsets.clone(),
            gmax: self.gmax.iter().map(|g| S::of(g.f64())).collect(),
            remainder: self.remainder.iter().map(|r| S::of(r.f64())).collect(),
            energy: self.energy,
            rot_energy: self.rot_energy,
            pending_half: self.pending_half,
            counters: self.counters.clone(),
        }
    }

    /// Checks that this is a state the engines can continue from: the sizes
    /// of the setup, finite velocities, positions inside the box, cell
    /// offsets that partition the particles in order, sane NTC bookkeeping,
    /// and a tracked energy that matches the velocities. Returns what is wrong.
    pub fn validate(&self, s: &Setup) -> Result<(), String> {
        let (n, m) = (s.physics.particles as usize, s.domain.cells() as usize);
        let p = &self.particles;
        // Disks store no v_z.
        let nz = if s.physics.dimension == crate::dimension::Dimension::Three { n } else { 0 };
        for (name, len, want) in [("vx", p.vx.len(), n), ("vy", p.vy.len(), n), ("vz", p.vz.len(), nz)] {
            if len != want {
                return Err(format!(
                    "{len} values of {name} for {want} ({n} {} of the scene)",
                    s.physics.dimension.particles_name()
                ));
            }
        }
        let dims = s.domain.dimensions();
        for (a, (name, v)) in [("x", &p.x), ("y", &p.y), ("z", &p.z)].into_iter().enumerate() {
            let want = if a < dims { n } else { 0 };
            if v.len() != want {
                return Err(format!(
                    "{} positions {name} for {want} (the scene's domain stores {dims} coordinates)",
                    v.len()
                ));
            }
        }
        let spins = if s.physics.roughness.is_some() { n } else { 0 };
        for (name, len) in [("sx", p.sx.len()), ("sy", p.sy.len()), ("sz", p.sz.len())] {
            if len != spins {
                return Err(format!(
                    "{len} spin values {name} for {spins} ({})",
                    if spins > 0 { "the scene's spheres are rough" } else { "the scene's spheres are smooth" }
                ));
            }
        }
        for i in 0..p.sx.len() {
            if !(p.sx[i].f64().is_finite() && p.sy[i].f64().is_finite() && p.sz[i].f64().is_finite()) {
                return Err(format!("particle {i} has a non-finite spin"));
            }
        }
        if self.offsets.len() != m + 1 || self.gmax.len() != m || self.remainder.len() != m {
            return Err(format!(
                "{} layer offsets, {} g_max and {} remainders for {m} layers",
                self.offsets.len(),
                self.gmax.len(),
                self.remainder.len()
            ));
        }
        if self.offsets[0] != 0 || self.offsets[m] as usize != n || self.offsets.windows(2).any(|w| w[0] > w[1]) {
            return Err("the layer offsets are not an ordered partition of the particles".into());
        }
        if let Some(i) = (0..n).find(|&i| !p.velocity(i).iter().all(|v| v.is_finite())) {
            return Err(format!("particle {i} has a non-finite velocity"));
        }
        // Positions inside the box. (The cell a particle is stored in is
        // that of the last bin stage; it may have streamed out of it since,
        // and the next bin stage sorts it again from x.)
        let at =
            |i: usize| -> Vec<f64> { [&p.x, &p.y, &p.z].iter().filter_map(|v| v.get(i)).map(|x| x.f64()).collect() };
        if let Some(i) = (0..p.x.len()).find(|&i| !s.domain.contains(&at(i))) {
            return Err(format!("particle {i} is at {:?}, outside the domain", at(i)));
        }
        for l in 0..m {
            let (g, r) = (self.gmax[l].f64(), self.remainder[l].f64());
            if !(g.is_finite() && g > 0.0 && (0.0..=1.0).contains(&r)) {
                return Err(format!("layer {l} has g_max = {g} and remainder {r}"));
            }
        }
        let e = p.kinetic_energy();
        if !(self.energy.is_finite() && (self.energy - e).abs() <= 1e-4 * e.max(1e-300)) {
            return Err(format!("its recorded energy {} does not match its velocities' {e}", self.energy));
        }
        if let Some(r) = s.physics.roughness {
            let e = r.rotational_energy(p.spin_square());
            if !(self.rot_energy.is_finite() && (self.rot_energy - e).abs() <= 1e-4 * e.max(1e-300)) {
                return Err(format!(
                    "its recorded rotational energy {} does not match its spins' {e}",
                    self.rot_energy
                ));
            }
        }
        Ok(())
    }
}
