//! The exact resistance functions of two equal hard spheres at any separation: the near-field
//! theory ([`super::near_field`]) near contact joined to the extrapolated multipole solve.

use super::near_field::jeffrey_onishi;
use super::{
    LubricationError, ResistanceFunctions, check_separation, multipole_resistance_extrapolated,
};
use crate::multipole::error::{MAX_ORDER, SolveError};
use crate::single_particle::Coefficients;
use crate::single_particle::Method;

/// Below this centre distance [`resistance`] takes the near-field theory, above it the
/// multipole solve. Chosen where the two agree to round-off: the largest relative mismatch of
/// the ten functions between [`jeffrey_onishi`] (100 terms) and the extrapolated order-20
/// multipole result is 2e-13 at s = 2.5 (test `join_is_continuous`); nearer contact the
/// multipole side converges too slowly: 7e-11 at 2.3, 2e-8 at 2.2, 4e-6 at 2.1, 5e-4 at 2.05
/// (X^A and Y^C_12 worst).
pub const JOIN_SEPARATION: f64 = 2.5;
/// Multipole order of [`resistance`] above the join (Aitken over `JOIN_ORDER - 2..=JOIN_ORDER`).
pub const JOIN_ORDER: usize = MAX_ORDER;
/// JO series terms of [`resistance`] below the join.
pub const SERIES_TERMS: usize = 100;

/// The exact resistance functions of two equal hard spheres at centre distance `s > 2`:
/// [`jeffrey_onishi`] below [`JOIN_SEPARATION`], the multipole solve at order [`JOIN_ORDER`]
/// extrapolated in the order above it. `coefficients` must describe hard spheres (gamma = 1
/// or y = inf); it is used as given if it reaches order 20, otherwise re-evaluated to order 20
/// (exact for hard spheres). Costs three pair solves (about 1 s) above the join, one series
/// evaluation (about 0.1 s) below it.
pub fn resistance(
    coefficients: &Coefficients,
    s: f64,
) -> Result<ResistanceFunctions, LubricationError> {
    check_separation(s)?;
    if coefficients.method != Method::HardSphereLimit {
        return Err(LubricationError::NotHardSphere {
            gamma: coefficients.particle.gamma(),
            y: coefficients.particle.y(),
        });
    }
    if s < JOIN_SEPARATION {
        return jeffrey_onishi(s, SERIES_TERMS);
    }
    let own;
    let coefficients = if coefficients.orders.len() >= JOIN_ORDER {
        coefficients
    } else {
        own = coefficients
            .particle
            .coefficients(JOIN_ORDER)
            .map_err(SolveError::from)?;
        &own
    };
    Ok(multipole_resistance_extrapolated(coefficients, s, JOIN_ORDER)?.0)
}
