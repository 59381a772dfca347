//! A level's configurations as the job service hands them out: a [`LevelJob`] (the particle
//! model, the job's seed and volume fraction, and the level as the job's plan states it)
//! regenerates configuration `k` from its seed stream (`csm_configs::generate(seed, k, N,
//! phi)`), solves it through [`crate::series`] and returns the wire form of its observables.
//! An order-difference level given the base level's merged values of a configuration solves
//! only its own order. Nothing here knows of leases' lifetimes or HTTP: the worker's batch
//! loop calls it, and so do the tests and the CLI that check merged results.

use std::sync::Arc;
use std::time::Instant;

use csm_physics::precision::Observables;
use csm_shared::service::{ConfigObservables, HqValues, JobSpec, Lease, LevelSpec};

use crate::series;

/// Why one configuration could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum SolveFailure {
    #[error("configuration {index}: {source}")]
    Config {
        index: u64,
        source: csm_configs::ConfigError,
    },
    #[error("configuration {index}: {source}")]
    Solve {
        index: u64,
        source: csm_physics::multipole::solver::SolveError,
    },
    #[error("configuration {index}: {source}")]
    Series {
        index: u64,
        source: series::SeriesError,
    },
    #[error("preparing the two-body tables: {0}")]
    Preparation(series::SeriesError),
    #[error("configuration {index}: the solve gave a non-finite {what}")]
    NonFinite { index: u64, what: &'static str },
}

/// What a level needs to solve its configurations: the particle model, the job's seed and
/// volume fraction, and the level as the job's plan states it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelJob {
    pub gamma: f64,
    pub y: f64,
    pub phi: f64,
    pub seed: u64,
    pub ewald_tolerance: f64,
    pub level: LevelSpec,
    /// `H(q)` up to this `|q| b` with every configuration.
    pub hq_qmax: Option<f64>,
}

impl LevelJob {
    pub fn of(lease: &Lease) -> LevelJob {
        LevelJob {
            gamma: lease.gamma,
            y: lease.y,
            phi: lease.phi,
            seed: lease.seed,
            ewald_tolerance: lease.ewald_tolerance,
            level: lease.level,
            hq_qmax: lease.hq_qmax,
        }
    }

    /// Level `level` of a stored job, as a lease of it would carry it (to solve the job's
    /// configurations outside the service, e.g. to check its merged results).
    pub fn of_spec(spec: &JobSpec, level: LevelSpec) -> LevelJob {
        LevelJob {
            gamma: spec.gamma,
            y: spec.y,
            phi: spec.phi,
            seed: spec.seed,
            ewald_tolerance: spec.ewald_tolerance,
            level,
            hq_qmax: spec.hq_qmax,
        }
    }

    /// The orders each configuration is solved at: the reference order first, if any.
    fn orders(&self) -> Vec<usize> {
        self.level
            .reference_order
            .into_iter()
            .chain(std::iter::once(self.level.order))
            .map(|o| o as usize)
            .collect()
    }

    /// The process-wide particle of this level (coefficients and two-body tables).
    pub fn particle(&self) -> Result<Arc<series::Particle>, SolveFailure> {
        series::shared_particle(self.gamma, self.y, self.level.order as usize)
            .map_err(SolveFailure::Preparation)
    }

    /// Fetches or builds the two-body tables of this level (its order and reference order).
    pub fn prepare(&self) -> Result<(), SolveFailure> {
        let particle = self.particle()?;
        if self.level.two_body {
            for order in self.orders() {
                particle
                    .correction(order)
                    .map_err(SolveFailure::Preparation)?;
            }
        }
        Ok(())
    }

    /// Regenerates configuration `index` and solves it: the level's observables, or for an
    /// order-difference level their differences `X(order) - X(reference_order)`. `reference`:
    /// the configuration's values at the reference order, when the server has them (the base
    /// level's merged result), so that only `order` is solved.
    pub fn solve_configuration(
        &self,
        index: u64,
        reference: Option<&ConfigObservables>,
    ) -> Result<ConfigObservables, SolveFailure> {
        let level = &self.level;
        let _span = tracing::info_span!(
            "solve",
            index,
            n = level.n,
            order = level.order,
            two_body = level.two_body,
            reference_order = level.reference_order
        )
        .entered();
        let start = Instant::now();
        let generated = csm_configs::generate(self.seed, index, level.n as usize, self.phi)
            .map_err(|source| SolveFailure::Config { index, source })?;
        let particle = self.particle()?;
        let reference = reference
            .filter(|r| r.index == index && level.reference_order.is_some())
            .map(|r| {
                (
                    r.observables(),
                    r.nu,
                    r.residual,
                    r.condition_estimate,
                    r.hq.clone(),
                )
            });
        let orders = if reference.is_some() {
            vec![level.order as usize]
        } else {
            self.orders()
        };
        let results = series::solve_orders(
            &generated.config,
            &particle,
            &orders,
            level.two_body,
            self.ewald_tolerance,
            self.hq_qmax,
        )
        .map_err(|source| SolveFailure::Series { index, source })?;
        let (Some(first), Some(top)) = (results.first(), results.last()) else {
            return Err(SolveFailure::Series {
                index,
                source: series::SeriesError::NoOrders,
            });
        };
        // The reference order's values: given, or solved here (`first`).
        let (base, base_nu, base_residual, base_condition, base_hq) = match reference {
            Some(r) => r,
            None => (
                first.observables,
                first.nu,
                first.residual,
                first.condition_estimate,
                first.hq.as_deref().map(hq_values),
            ),
        };
        let top_hq = top.hq.as_deref().map(hq_values);
        let (values, nu, hq) = if level.reference_order.is_some() {
            let hq = match (top_hq, base_hq) {
                (Some(t), Some(b)) => Some(t.difference(&b).ok_or(SolveFailure::NonFinite {
                    index,
                    what: "H(q) (the reference has other shells)",
                })?),
                (None, _) => None,
                (Some(_), None) => {
                    return Err(SolveFailure::NonFinite {
                        index,
                        what: "H(q) (the reference has none)",
                    });
                }
            };
            (
                top.observables.difference(&base),
                top.nu.zip(base_nu).map(|(a, b)| a - b),
                hq,
            )
        } else {
            (top.observables, top.nu, top_hq)
        };
        let residual = results
            .iter()
            .map(|o| o.residual)
            .fold(base_residual, f64::max);
        check_finite(index, &values, residual)?;
        let Observables { dt, dr, k, eta } = values;
        let condition = results
            .iter()
            .map(|o| o.condition_estimate)
            .fold(base_condition, f64::max);
        let seconds = start.elapsed().as_secs_f64();
        tracing::debug!(seconds, dt, "configuration solved");
        Ok(ConfigObservables {
            index,
            dt,
            dr,
            k,
            eta,
            nu,
            residual,
            condition_estimate: if condition.is_finite() {
                condition
            } else {
                f64::MAX
            },
            seconds,
            hq,
        })
    }
}

/// A non-finite observable or residual is a failed configuration, not a value to merge (the
/// server's averages would turn NaN for the whole level).
fn check_finite(index: u64, values: &Observables<f64>, residual: f64) -> Result<(), SolveFailure> {
    for (what, v) in [
        ("Dt", Some(values.dt)),
        ("Dr", Some(values.dr)),
        ("K", Some(values.k)),
        ("eta", values.eta),
        ("residual", Some(residual)),
    ] {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(SolveFailure::NonFinite { index, what });
        }
    }
    Ok(())
}

/// The wire form of one configuration's `H(q)` shells.
fn hq_values(shells: &[csm_physics::multipole::hydrodynamic_function::Shell]) -> HqValues {
    HqValues {
        n2: shells.iter().map(|s| s.n2).collect(),
        h: shells.iter().map(|s| s.h).collect(),
        h_distinct: shells.iter().map(|s| s.h_distinct).collect(),
        s: shells.iter().map(|s| s.s).collect(),
    }
}
