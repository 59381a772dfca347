//! Physics of core-shell particles in Stokes flow, in units b = 1, eta0 = 1.
//!
//! This crate knows nothing of HTTP, SQL or JSON: it takes numbers and returns numbers, with
//! typed errors. Layers (each its own module, each tested against external references):
//!
//! * [`single_particle`]: the exact scattering coefficients `A_l0, A_l1, A_l2, B_l2` and the
//!   single-particle friction operator Z0 — the only place the particle model enters.
//! * [`multipole`]: the N-body force multipole method in unbounded fluid or a periodic cube
//!   (Ewald sums), two spheres on a common axis, and the projections onto mobilities and
//!   stresslets.
//! * [`lubrication`] and [`two_body`]: the exact two-sphere resistance functions and the
//!   two-body correction built from them.
//! * [`extrapolation`] and [`precision`]: statistics over configurations, extrapolation in
//!   the multipole order, and the finite-size terms.
//! * [`units`]: conversion of the dimensionless results to SI units.
//!
//! [`real`] and [`bessel`] are the numerical substrate of the single-particle layer, [`erfcx`]
//! of the real-space Ewald sums, [`aitken`] of the pair solvers' extrapolation in the order.

pub mod aitken;
pub mod bessel;
pub mod erfcx;
pub mod extrapolation;
pub mod finite_size_residual;
pub mod hq_estimate;
pub mod lubrication;
pub mod multipole;
pub mod precision;
pub mod real;
pub mod single_particle;
pub mod two_body;
pub mod units;

pub use single_particle::{
    Coefficients, CoreShell, Method, ScatteringCoefficients, SingleParticleError, Z0Block,
};
