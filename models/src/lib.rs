//! The closed-form ("cheap") models that users pick instead of a multipole code, as library
//! functions: the hydrodynamic radius ratio of a core-shell particle, the annulus-model fits of
//! Riest, Eckert, Richtering & Nägele, Soft Matter 11, 2821 (2015) as coded by Park & Nägele,
//! J. Chem. Phys. 153, 104906 (2020), the effective-hard-sphere models and Stokes–Einstein
//! (docs/models.md). `csm models` charts them against our precise values; the comparison,
//! verdicts and plots stay in the CLI. [`stats`] holds the statistics that judge reported
//! errors (coverage, chi-squared) and the weighted line fit of the finite-size studies.
//!
//! Units and normalization as in `csm-physics`: b = 1, `Dt/D0t` relative to the isolated
//! particle's own `D0t`, `K = U/U0`, `eta_inf/eta0` relative to the solvent.

pub mod closed_form;
pub mod error;
pub mod model;
pub mod quantity;
pub mod stats;

pub use closed_form::{
    LAMBDA_V_MIN_GAMMA_H, Prediction, annulus, dt_fit, hard_sphere, hard_sphere_ah_model,
    hard_sphere_b_model, hard_sphere_dr, hydrodynamic_radius_model, hydrodynamic_ratio, k_fit,
    lambda_k_fit, lambda_t_fit, lambda_v_fit, saito_annulus, saito_hard_sphere, saito_viscosity,
    single_particle_ratios, stokes_einstein_model,
};
pub use error::ModelError;
pub use model::{MODELS, Model};
pub use quantity::Quantity;
