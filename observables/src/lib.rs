//! The bottom of csm: the four per-configuration observables (`Dt/D0t`, `Dr/D0r`, `K`,
//! `eta_inf/eta0`) as one shape, [`Observables<T>`], and the exact running statistics kept per
//! observable, [`Stats`], [`CoStats`] and [`JointStats`]. The solver returns `Observables<f64>`, the precision
//! scheme keeps `Observables<Stats>`, and the service's wire types are a serializable twin of
//! the same statistics, converted in one place (`csm_shared::service::Partial`).
//!
//! No dependencies: the HTTP client and the wire types build on this crate without pulling in
//! the numerics.

mod observables;
mod stats;

pub use observables::{
    EtaMismatch, Observables, STRESSLET_MIN_ORDER, has_stresslets, merge_present,
};
pub use stats::{CoStats, DimensionMismatch, JointStats, Stats};
