//! The solve's request and output types that the steps share (so that the steps import them
//! from here, and the solver's root only re-exports them), and the one dense inverse.

use faer::Mat;

use crate::multipole::error::SolveError;

/// Where the particles live: unbounded fluid, or a periodic cube (Hasimoto frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Boundary {
    Unbounded,
    /// Cube edge in units of b, and the relative tolerance of the Ewald sums.
    Periodic {
        box_length: f64,
        tolerance: f64,
    },
}

/// What [`solve`] keeps beyond the mobility and the stresslets, for the two-body correction
/// ([`crate::two_body::corrected::solve_corrected`]) and the pair tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SolveOptions {
    /// The friction `X^T M^-1 X` (6N x 6N, solver units), [`Solution::friction`].
    pub keep_friction: bool,
    /// The grand resistance (order >= 2), [`Solution::grand`].
    pub keep_grand: bool,
}

/// The grand resistance of the rigid-motion and strain unknowns (solver units: the friction
/// is physical, forces and torques on the fluid per unit velocity; strain slot `k` is the
/// unit incident field `c_{2k2} = 1`, whose stresslet response is `-m_{2k2}`): `uu` is
/// `6N x 6N`, `ue` is `6N x 5N` (column `5p + k`: strain `k` on particle `p` alone), `ee`
/// `5N x 5N`. The viscosity per particle is `tr(S^T (ee - ue^T uu^-1 ue) S) / (250 N)` with `S`
/// the sum over particles.
#[derive(Clone, Debug)]
pub struct GrandResistance {
    pub uu: Mat<f64>,
    pub ue: Mat<f64>,
    pub ee: Mat<f64>,
}

/// The inverse of a symmetric positive definite matrix, by Cholesky.
pub(crate) fn inverse_spd(a: &Mat<f64>) -> Result<Mat<f64>, SolveError> {
    let llt = a
        .llt(faer::Side::Lower)
        .map_err(|_| SolveError::NotPositiveDefinite { pivot: usize::MAX })?;
    Ok(faer::linalg::solvers::DenseSolveCore::inverse(&llt))
}
