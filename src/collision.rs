//! The collision models (docs/method.md §2, §8): the rule by which two
//! particles with relative velocity g and impact direction σ̂ collide, and
//! the coefficients both engines take from it, derived here once.
//!
//! - Smooth inelastic spheres: v_i′ = v_i − η_n (g·σ̂)σ̂, v_j′ = v_j +
//!   η_n (g·σ̂)σ̂, η_n = (1 + α)/2.
//! - Rough spheres (spin velocities s = σω/2): with the contact velocity
//!   g_c = g − σ̂ × (s_i + s_j) and its tangential part t = g_c − (g·σ̂)σ̂,
//!   Δ = η_n (g·σ̂)σ̂ + η_t t, v_i −= Δ, v_j += Δ, s_i, s_j −= (η_t/κ) σ̂ × t,
//!   η_t = (1 + β)κ/(2(1 + κ)).
//!
//! The CPU engine matches on [`CollisionModel`] (`cpu::collide`); the GPU
//! engine passes [`CollisionModel::kernel_coefficients`] to `collide.wgsl`,
//! which takes the smooth rule where η_t = 0. A new model is a variant here,
//! its CPU rule and its WGSL twin.

/// How particles collide.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CollisionModel {
    /// Smooth inelastic hard spheres of normal restitution α.
    Smooth { alpha: f64 },
    /// Rough spheres: normal restitution α and the tangential rule.
    Rough { alpha: f64, rule: RoughRule },
}

/// The coefficients of the rough collision rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoughRule {
    /// η_t = (1 + β)κ/(2(1 + κ)).
    pub eta_t: f64,
    /// η_t/κ: the spin change per unit of σ̂ × t.
    pub spin: f64,
    /// κ = 4I/(mσ²), to count the rotational energy κ s²/2.
    pub inertia: f64,
}

impl RoughRule {
    pub fn new(r: &crate::theory::Rough) -> Self {
        RoughRule { eta_t: r.eta_t(), spin: r.eta_t() / r.inertia, inertia: r.inertia }
    }
}

impl CollisionModel {
    /// Restitution α, rough where the spheres have a rough theory (β > −1;
    /// [`crate::scene::Setup::collision_model`] is the scene's).
    pub fn new(alpha: f64, rough: Option<&crate::theory::Rough>) -> Self {
        match rough {
            Some(r) => CollisionModel::Rough { alpha, rule: RoughRule::new(r) },
            None => CollisionModel::Smooth { alpha },
        }
    }

    /// The normal restitution α.
    pub fn alpha(&self) -> f64 {
        match *self {
            CollisionModel::Smooth { alpha } | CollisionModel::Rough { alpha, .. } => alpha,
        }
    }

    /// Whether collisions change spins (and the rotational energy is counted).
    pub fn is_rough(&self) -> bool {
        matches!(self, CollisionModel::Rough { .. })
    }

    /// (η_t, η_t/κ, κ) as the collide kernel reads them (`RunParams`); all
    /// zero for smooth spheres.
    pub fn kernel_coefficients(&self) -> [f32; 3] {
        match self {
            CollisionModel::Smooth { .. } => [0.0; 3],
            CollisionModel::Rough { rule, .. } => [rule.eta_t as f32, rule.spin as f32, rule.inertia as f32],
        }
    }
}
