//! The corrected solve: the plain solve of a configuration with the tabulated pair
//! corrections of [`super::pairs`] added to its friction and, with stresslets, to its grand
//! resistance.

use std::f64::consts::PI;

use faer::Mat;

use super::PairCorrection;
use super::pairs::{add_to_friction, add_to_grand, periodic_images};
use crate::multipole::basis::{has_stresslets, q_tensors};
use crate::multipole::error::{MAX_ORDER, SolveError};
use crate::multipole::solver::{
    self, Boundary, GrandResistance, Solution, SolveOptions, inverse_spd, normalized_mobility,
};
use crate::single_particle::Coefficients;

/// [`solver::solve`] with the two-body (lubrication) correction for every pair closer than
/// the correction's cutoff; without a correction, the plain solve. The rigid-body friction gets
/// the exact pair friction minus the order-L pair (Jeffrey–Onishi near contact for hard
/// spheres) before it is inverted: the mobility, so `Dt`, `Dr`, `K`. When the correction
/// carries a stresslet table ([`PairCorrection::has_stresslet`], order >= 2), the strain
/// problem (stresslets, `nu`) is solved from the grand resistance with all three blocks (`uu`,
/// `ue`, `ee`) corrected by the exact pair (order [`EXACT_ORDER`], extrapolated) minus the
/// order-L pair, one consistent set, because the strain response is a Schur complement in which
/// the large near-contact terms of the blocks cancel (a corrected `uu` next to an uncorrected
/// `ue` would not cancel). At order 1 there is no strain problem.
pub fn solve_corrected(
    positions: &[[f64; 3]],
    boundary: &Boundary,
    coefficients: &Coefficients,
    order: usize,
    correction: Option<&PairCorrection>,
) -> Result<Solution, SolveError> {
    let Some(c) = correction else {
        return solver::solve(
            positions,
            boundary,
            coefficients,
            order,
            SolveOptions::default(),
        );
    };
    if (1..=MAX_ORDER).contains(&order) && c.order() != order {
        return Err(SolveError::CorrectionOrder {
            table: c.order(),
            order,
        });
    }
    let _span = tracing::info_span!("two_body_correction", n = positions.len(), order).entered();
    let stresslet = c.has_stresslet() && has_stresslets(order);
    let mut sol =
        solver::solve_for_correction(positions, boundary, coefficients, order, stresslet)?;
    let t0 = std::time::Instant::now();
    let images = match *boundary {
        Boundary::Unbounded => vec![[0.0; 3]],
        Boundary::Periodic { box_length, .. } => periodic_images(box_length, c.cutoff()),
    };
    let mut friction = sol
        .friction
        .take()
        .ok_or(SolveError::NonFinite("friction"))?;
    sol.corrected_pairs = add_to_friction(c, positions, &images, &mut friction)?;
    // The inverse is not bitwise symmetric: each column goes to its own place.
    sol.mobility = normalized_mobility(&inverse_spd(&friction)?, false)?;
    if let Some(g) = sol.grand.take() {
        strain_from_corrected_grand(c, positions, &images, g, &mut sol)?;
    }
    sol.seconds_projection += t0.elapsed().as_secs_f64();
    Ok(sol)
}

/// The strain problem from the grand resistance with the pair corrections of all three
/// blocks: force- and torque-free particles, `m = -(ee - ue^T uu^-1 ue) S`; replaces the
/// stresslets and the viscosity of `sol`.
fn strain_from_corrected_grand(
    c: &PairCorrection,
    positions: &[[f64; 3]],
    images: &[[f64; 3]],
    g: GrandResistance,
    sol: &mut Solution,
) -> Result<(), SolveError> {
    let np = positions.len();
    let (mut uu, mut ue, mut ee) = (g.uu, g.ue, g.ee);
    add_to_grand(c, positions, images, &mut uu, &mut ue, &mut ee)?;
    let llt = uu
        .llt(faer::Side::Lower)
        .map_err(|_| SolveError::NotPositiveDefinite { pivot: usize::MAX })?;
    let sum = Mat::<f64>::from_fn(5 * np, 5, |r, k| if r % 5 == k { 1.0 } else { 0.0 });
    let ue_s: Mat<f64> = &ue * &sum;
    let schur_s: Mat<f64> =
        &ee * &sum - ue.transpose() * faer::linalg::solvers::Solve::solve(&llt, &ue_s);
    let qs = q_tensors();
    let mut trace = 0.0;
    for (k, per_strain) in sol.stresslets.iter_mut().enumerate() {
        for (p, s_out) in per_strain.iter_mut().enumerate() {
            *s_out = [0.0; 9];
            for (kp, qt) in qs.iter().enumerate() {
                let mk = -schur_s[(5 * p + kp, k)];
                for c9 in 0..9 {
                    s_out[c9] += (4.0 * PI / 15.0) * mk * qt[c9] / (20.0 * PI / 3.0);
                }
            }
            trace += schur_s[(5 * p + k, k)];
        }
    }
    let nu = trace / (250.0 * np as f64);
    if !nu.is_finite() {
        return Err(SolveError::NonFinite("stresslet"));
    }
    sol.viscosity_per_particle = Some(nu);
    Ok(())
}
