//! Why a multipole solve failed, and the limits it checks against: shared by the N-body
//! solver ([`super::solver`]) and the coaxial pair solver ([`super::coaxial_pair`]), so that
//! neither imports the other.

use thiserror::Error;

use crate::single_particle::SingleParticleError;

/// Why a configuration could not be solved.
#[derive(Debug, Error)]
pub enum SolveError {
    #[error("multipole order must be between 1 and {max}, got {got}")]
    InvalidOrder { got: usize, max: usize },
    #[error("the configuration has no particles")]
    Empty,
    #[error("particles {i} and {j} overlap (centre distance {distance} < 2b)")]
    Overlap { i: usize, j: usize, distance: f64 },
    #[error("particle {0} has a non-finite position")]
    NonFinitePosition(usize),
    #[error("the single-particle coefficients do not reach order {0}")]
    MissingOrders(usize),
    #[error(transparent)]
    SingleParticle(#[from] SingleParticleError),
    #[error(
        "the multipole matrix is not positive definite (Cholesky failed at pivot {pivot}); the configuration is too close to contact for this order"
    )]
    NotPositiveDefinite { pivot: usize },
    #[error(
        "the multipole matrix would have dimension {dimension} ({gib:.1} GiB), above the {limit_gib} GiB this solver allows: use fewer particles or a lower order"
    )]
    TooLarge {
        dimension: usize,
        gib: f64,
        limit_gib: f64,
    },
    #[error("the periodic cube edge must be a finite number >= 2 (units of b), got {0}")]
    BadBox(f64),
    #[error("the Ewald tolerance must lie in [1e-16, 1e-2], got {0}")]
    BadTolerance(f64),
    #[error(
        "particles {i} and {j} are hard spheres at contact (centre distance {distance}): their two-body (lubrication) friction is infinite"
    )]
    TouchingHardSpheres { i: usize, j: usize, distance: f64 },
    #[error(
        "the two-body correction was tabulated for order {table}, the solve is at order {order}"
    )]
    CorrectionOrder { table: usize, order: usize },
    #[error("the solve produced a non-finite {0}")]
    NonFinite(&'static str),
}

/// Largest dense multipole matrix allocated, in GiB (the machines this runs on have 24 GiB;
/// refusing up front beats an allocation abort).
pub const MAX_MATRIX_GIB: f64 = 16.0;

/// Highest order accepted by the unbounded solver.
pub const MAX_ORDER: usize = 20; // the real-basis slots are tabulated up to |m| = 20

/// Overlap tolerance: centre distances down to `2 - OVERLAP_TOLERANCE` count as touching (the
/// same number the configuration files are checked with, so every valid file solves).
pub const OVERLAP_TOLERANCE: f64 = 1e-9;
