//! One configuration solved at a series of multipole orders, with or without the two-body
//! (lubrication) correction: the unit of work of every precision level, shared by the worker
//! and by `csm reproduce`.
//!
//! The exact two-body table of a particle model is the same for every configuration and
//! every order, so it comes from [`crate::pair_cache`] (once per process, and from the disk
//! cache across processes); a [`Particle`] keeps the cheap per-order corrections built from it.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use csm_configs::Config;
use csm_physics::CoreShell;
use csm_physics::lubrication::LubricationError;
use csm_physics::multipole::hydrodynamic_function::{HydrodynamicFunctionError, Shell, shells};
use csm_physics::multipole::observables::transport;
use csm_physics::multipole::solver::{Boundary, SolveError};
use csm_physics::precision::Observables;
use csm_physics::single_particle::{Coefficients, SingleParticleError};
use csm_physics::two_body::PairCorrection;
use csm_physics::two_body::corrected::solve_corrected;

#[derive(Debug, thiserror::Error)]
pub enum SeriesError {
    #[error(transparent)]
    SingleParticle(#[from] SingleParticleError),
    #[error("two-body correction: {0}")]
    TwoBody(#[from] LubricationError),
    #[error("two-body table: {0}")]
    TwoBodyTable(#[from] crate::pair_cache::CacheError),
    #[error(transparent)]
    Solve(#[from] SolveError),
    #[error("the configuration is not periodic")]
    NotPeriodic,
    #[error("no multipole order to solve at")]
    NoOrders,
    #[error("H(q): {0}")]
    Hq(#[from] HydrodynamicFunctionError),
}

/// A particle model with its coefficients and its (lazily built) per-order two-body
/// corrections.
pub struct Particle {
    pub gamma: f64,
    pub y: f64,
    pub coefficients: Coefficients,
    corrections: Mutex<HashMap<usize, Arc<PairCorrection>>>,
}

impl Particle {
    /// Coefficients up to `max_order` (at least 2, for the stresslets).
    pub fn new(gamma: f64, y: f64, max_order: usize) -> Result<Self, SeriesError> {
        let coefficients = CoreShell::new(gamma, y)?.coefficients(max_order.max(2))?;
        Ok(Particle {
            gamma,
            y,
            coefficients,
            corrections: Mutex::new(HashMap::new()),
        })
    }

    /// The two-body correction at `order` (built on first use from the process-wide exact
    /// table of this particle model, which serves every order).
    pub fn correction(&self, order: usize) -> Result<Arc<PairCorrection>, SeriesError> {
        if let Some(c) = self
            .corrections
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&order)
        {
            return Ok(c.clone());
        }
        let (exact, _) = crate::pair_cache::exact_table(&self.coefficients)?;
        let start = Instant::now();
        let c = Arc::new(exact.at_order(&self.coefficients, order)?);
        tracing::debug!(
            order,
            seconds = start.elapsed().as_secs_f64(),
            "two-body correction tabulated"
        );
        self.corrections
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(order, c.clone());
        Ok(c)
    }
}

/// The process-wide particle of `(gamma, y)` with coefficients to at least `max_order`: the
/// worker solves batch after batch of the same job, and the per-order corrections outlive a
/// batch. Kept for the life of the process (a few particle models at most).
pub fn shared_particle(gamma: f64, y: f64, max_order: usize) -> Result<Arc<Particle>, SeriesError> {
    type Cache = Mutex<HashMap<(u64, u64, usize), Arc<Particle>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (gamma.to_bits(), y.to_bits(), max_order.max(2));
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    // Held while the coefficients are computed (milliseconds), so that concurrent batches
    // share one particle and hence one two-body table, which is built once per process.
    let mut map = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = map.get(&key) {
        return Ok(p.clone());
    }
    let p = Arc::new(Particle::new(gamma, y, max_order)?);
    map.insert(key, p.clone());
    Ok(p)
}

/// The transport coefficients of one configuration at one order, and what it cost.
#[derive(Clone, Debug)]
pub struct OrderResult {
    pub order: usize,
    /// The four observables, as the precision scheme tallies them.
    pub observables: Observables<f64>,
    /// The stresslet viscosity per particle (`None` at order 1).
    pub nu: Option<f64>,
    pub residual: f64,
    pub condition_estimate: f64,
    pub seconds: f64,
    /// `H(q)` per shell, when asked for.
    pub hq: Option<Vec<Shell>>,
}

/// Solves `config` (periodic) at each of `orders`, with the two-body correction if asked, and
/// `H(q)` up to `hq_qmax` if given.
pub fn solve_orders(
    config: &Config,
    particle: &Particle,
    orders: &[usize],
    two_body: bool,
    tolerance: f64,
    hq_qmax: Option<f64>,
) -> Result<Vec<OrderResult>, SeriesError> {
    let phi = config.volume_fraction().ok_or(SeriesError::NotPeriodic)?;
    let boundary = Boundary::Periodic {
        box_length: config.box_length,
        tolerance,
    };
    orders
        .iter()
        .map(|&order| {
            let correction = if two_body {
                Some(particle.correction(order)?)
            } else {
                None
            };
            let t0 = Instant::now();
            let sol = solve_corrected(
                &config.positions,
                &boundary,
                &particle.coefficients,
                order,
                correction.as_deref(),
            )?;
            let hq = hq_qmax
                .map(|q_max| {
                    shells(
                        &sol,
                        &config.positions,
                        config.box_length,
                        &particle.coefficients,
                        q_max,
                    )
                })
                .transpose()?;
            Ok(OrderResult {
                hq,
                order,
                observables: transport(&sol, &particle.coefficients, Some(phi)),
                nu: sol.viscosity_per_particle,
                residual: sol.residual,
                condition_estimate: sol.condition_estimate,
                seconds: t0.elapsed().as_secs_f64(),
            })
        })
        .collect()
}
