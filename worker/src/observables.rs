//! The per-configuration observables, in one place: what `csm solve` reports for a periodic
//! configuration, computed from a [`Solution`].

use csm_physics::multipole::solver::Solution;
use csm_physics::single_particle::Coefficients;

/// `Dt/D0t`, `Dr/D0r`, `K`, `eta_inf/eta0` and `nu` of one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observables {
    pub dt: f64,
    pub dr: f64,
    pub k: f64,
    /// `None` at order 1 (no stresslets).
    pub eta: Option<f64>,
    pub nu: Option<f64>,
}

/// The worker's view of [`csm_physics::multipole::observables::transport`] (the one place the
/// formulas live), for a periodic cube of volume fraction `phi`.
pub fn observables(solution: &Solution, coefficients: &Coefficients, phi: f64) -> Observables {
    let t = csm_physics::multipole::observables::transport(solution, coefficients, Some(phi));
    Observables {
        dt: t.dt,
        dr: t.dr,
        k: t.k,
        eta: t.eta,
        nu: solution.viscosity_per_particle,
    }
}
