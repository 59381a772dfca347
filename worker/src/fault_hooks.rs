//! Fault injection for the reliability tests: a worker that sleeps before each configuration
//! (`CSM_WORKER_DEBUG_DELAY_MS`), aborts the process on one configuration
//! (`CSM_WORKER_DEBUG_POISON=SEED:INDEX`, standing in for a solver that crashes) or panics on
//! one (`CSM_WORKER_DEBUG_PANIC=SEED:INDEX`, standing in for a solver bug).
//!
//! Compiled only with the `fault-hooks` feature (the `csm` package forwards it as its own), so
//! that the user's binary can neither be slowed nor crashed through its environment and
//! carries none of these names. Without it [`FaultHooks`] is an empty type whose methods do
//! nothing, and the batch loop reads the same either way.

/// Whether this build has the hooks (`csm --version` says so, for `csm-lab chaos` to check the
/// binary it drives).
pub const ENABLED: bool = cfg!(feature = "fault-hooks");

#[cfg(feature = "fault-hooks")]
mod enabled {
    use std::sync::atomic::AtomicBool;
    use std::time::Duration;

    /// The faults a worker process injects, read from its environment.
    #[derive(Clone, Debug, Default)]
    pub struct FaultHooks {
        /// Sleep before each configuration (`CSM_WORKER_DEBUG_DELAY_MS`).
        pub delay: Duration,
        /// A configuration `(seed, index)` on which the process aborts
        /// (`CSM_WORKER_DEBUG_POISON`).
        pub poison: Option<(u64, u64)>,
        /// A configuration `(seed, index)` whose solve panics (`CSM_WORKER_DEBUG_PANIC`).
        pub panic: Option<(u64, u64)>,
    }

    impl FaultHooks {
        pub fn from_env() -> FaultHooks {
            FaultHooks {
                delay: std::env::var("CSM_WORKER_DEBUG_DELAY_MS")
                    .ok()
                    .and_then(|v| v.parse().ok())
                    .map(Duration::from_millis)
                    .unwrap_or_default(),
                poison: std::env::var("CSM_WORKER_DEBUG_POISON")
                    .ok()
                    .and_then(|v| parse_seed_index(&v)),
                panic: std::env::var("CSM_WORKER_DEBUG_PANIC")
                    .ok()
                    .and_then(|v| parse_seed_index(&v)),
            }
        }

        /// Before each configuration, ahead of the stop and lost-lease checks: the delay (cut
        /// short when `stop` rises).
        pub fn before_configuration(&self, stop: &AtomicBool) {
            if !self.delay.is_zero() {
                crate::nap::nap(self.delay, stop);
            }
        }

        /// Just before configuration `(seed, index)` is solved: aborts the process if it is
        /// the poisoned one (no unwinding, no release: a crash as the server sees it).
        pub fn before_solve(&self, seed: u64, index: u64) {
            if self.poison == Some((seed, index)) {
                tracing::error!(
                    seed,
                    index,
                    "poisoned configuration (CSM_WORKER_DEBUG_POISON): aborting the process"
                );
                std::process::abort();
            }
        }

        /// Inside the solve's `catch_unwind`: panics on the configuration of
        /// `CSM_WORKER_DEBUG_PANIC`.
        pub fn in_solve(&self, seed: u64, index: u64) {
            if self.panic == Some((seed, index)) {
                panic!("poisoned configuration (CSM_WORKER_DEBUG_PANIC)");
            }
        }
    }

    /// `SEED:INDEX` of `CSM_WORKER_DEBUG_POISON` and `CSM_WORKER_DEBUG_PANIC`.
    fn parse_seed_index(v: &str) -> Option<(u64, u64)> {
        let (seed, index) = v.split_once(':')?;
        Some((seed.trim().parse().ok()?, index.trim().parse().ok()?))
    }
}

#[cfg(feature = "fault-hooks")]
pub use enabled::FaultHooks;

/// Without the `fault-hooks` feature: no faults, and nothing read from the environment.
#[cfg(not(feature = "fault-hooks"))]
#[derive(Clone, Debug, Default)]
pub struct FaultHooks;

#[cfg(not(feature = "fault-hooks"))]
impl FaultHooks {
    pub fn from_env() -> FaultHooks {
        FaultHooks
    }

    #[inline(always)]
    pub fn before_configuration(&self, _stop: &std::sync::atomic::AtomicBool) {}

    #[inline(always)]
    pub fn before_solve(&self, _seed: u64, _index: u64) {}

    #[inline(always)]
    pub fn in_solve(&self, _seed: u64, _index: u64) {}
}
