//! The names of the observables a run reports (docs/method.md §4), one
//! variant each: the observer stores its estimates under these names only,
//! and a name asked for by a scene or a caller is parsed into one, so that a
//! misspelt name is an error that lists the real ones.

crate::named_enum! {
    /// An observable of [`crate::observe::Results::observables`].
    pub enum Observable {
        /// ⟨e⟩ = ⟨E⟩/N (stationary states).
        EnergyPerParticle => "energy_per_particle",
        /// T = (2/3)(E − |P|²/2N)/N.
        Temperature => "temperature",
        /// ε = ⟨E⟩/E_h − 1, with the reference's error.
        Epsilon => "epsilon",
        /// σ_E² = ⟨(E − ⟨E⟩)²⟩/⟨E⟩².
        SigmaE2 => "sigma_e2",
        /// N σ_E².
        NSigmaE2 => "n_sigma_e2",
        /// ⟨c²⟩ per particle (stationary states).
        C2 => "c2",
        /// a2 = (3/5)⟨c⁴⟩/⟨c²⟩² − 1.
        A2 => "a2",
        /// ζ = Σ loss / Σ E Δs (stationary states).
        Zeta => "zeta",
        /// ζ* = Σ loss / Σ E v_T Δs.
        ZetaStar => "zeta_star",
        /// ν* = 2 Σ collisions / (N Σ v_T Δs).
        CollisionFrequency => "collision_frequency",
        /// Collisions per particle and trajectory in the sampling window.
        CollisionsPerParticleSampled => "collisions_per_particle_sampled",
        /// ζ* of the Haff-law fit (free cooling).
        HaffZetaStar => "haff_zeta_star",
        /// Rough spheres: T_rot = κ⟨s²⟩/3 (stationary states).
        RotationalTemperature => "rotational_temperature",
        /// Rough spheres: T_rot/T_tr; a mixture: T_0/T_1 of its first two species.
        TemperatureRatio => "temperature_ratio",
        /// Rough spheres: a2 of the spins.
        A2Rot => "a2_rot",
        /// Rough spheres: ⟨c²s²⟩/(⟨c²⟩⟨s²⟩) − 1.
        SpinVelocityCorrelation => "spin_velocity_correlation",
        /// Rough spheres: ζ_rot = Σ rot_loss / Σ E_rot Δs.
        ZetaRot => "zeta_rot",
        /// Rough spheres: ζ_rot/ζ_tr.
        ZetaRatio => "zeta_ratio",
        /// A box: the flow's share of the kinetic energy, Σ_c |P_c|²/(2n_c) / E.
        FlowEnergyFraction => "flow_energy_fraction",
        /// A box: ½⟨|∇ × u|²⟩ over the cells.
        Enstrophy => "enstrophy",
        /// A box: ⟨(n_c/N̄_c − 1)²⟩ over the cells.
        DensityVariance => "density_variance",
        /// A box: the share of the cells in the largest face-connected set with n_c > 2N̄_c.
        LargestCluster => "largest_cluster",
        /// A mixture's box: the first species' segregation index
        /// ⟨(n_0c − x_0 n_c)²/(x_0(1 − x_0) n_c)⟩ over the occupied cells (≈ 1 mixed at random).
        SegregationIndex => "segregation_index",
        /// A mixture's box: the first species' fraction in the dense cells (n_c > 2N̄_c) over x_0.
        ClusterComposition => "cluster_composition",
        /// A sheared gas: a* = a/ν₀, ν₀ = p/η₀ at the sample's T (docs/method.md §13).
        ReducedShearRate => "reduced_shear_rate",
        /// A sheared gas: η* = −P_xy/(η₀ a) = −P*_xy/a*.
        ReducedViscosity => "reduced_viscosity",
        /// A sheared gas: P*_xx = P_xx/p.
        PressureXx => "pressure_xx",
        /// P*_yy.
        PressureYy => "pressure_yy",
        /// P*_zz (spheres).
        PressureZz => "pressure_zz",
        /// P*_xy.
        PressureXy => "pressure_xy",
        /// (P_xx − P_yy)/p.
        NormalStressDifference => "normal_stress_difference",
        /// (P_yy − P_zz)/p (spheres).
        SecondNormalStressDifference => "second_normal_stress_difference",
        /// ζ/ν₀ from the loss tallies.
        ShearCoolingRate => "shear_cooling_rate",
        /// 2a*(−P*_xy)/(d ζ/ν₀) − 1: the steady energy balance, 0 within errors.
        ShearEnergyBalance => "shear_energy_balance",
        /// A sheared gas: the x marginal's cumulant ⟨c_x⁴⟩/(3⟨c_x²⟩²) − 1.
        CumulantX => "cumulant_x",
        /// The y marginal's.
        CumulantY => "cumulant_y",
        /// The z marginal's (spheres).
        CumulantZ => "cumulant_z",
    }
}

impl Observable {
    /// The observables an accuracy target (`run.target`) can follow.
    pub const TARGETS: [Observable; 9] = [
        Observable::Epsilon,
        Observable::Temperature,
        Observable::EnergyPerParticle,
        Observable::SigmaE2,
        Observable::NSigmaE2,
        Observable::A2,
        Observable::ZetaStar,
        Observable::Zeta,
        Observable::CollisionFrequency,
    ];
}
