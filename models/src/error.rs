//! The error of the models: why one could not be evaluated.

use csm_physics::SingleParticleError;
use thiserror::Error;

/// Why a model could not be evaluated.
#[derive(Debug, Error, PartialEq)]
pub enum ModelError {
    /// `gamma` or `y` is outside the particle's range.
    #[error(transparent)]
    Particle(#[from] SingleParticleError),
    /// The particle is valid but its single-particle coefficients could not be computed.
    // The physics error is part of the message rather than a `source`, so that a chain
    // printed with `{:#}` names it once.
    #[error("single-particle coefficients at gamma = {gamma}, y = {y}: {error}")]
    Coefficients {
        gamma: f64,
        y: f64,
        error: SingleParticleError,
    },
}
