//! Every limit of the service in one place: what a request may ask for, what a post may
//! carry, and the defaults of a target job. The HTTP layer and the OpenAPI document read
//! them from here.

/// Largest request body accepted (a result post of 1000 configurations is about 250 kB).
pub const BODY_LIMIT: usize = 1 << 20;
/// Fewest particles of a level (a periodic cube of one particle has no pair to average).
pub const MIN_N: u32 = 2;
/// Largest particle count of a level.
pub const MAX_N: u32 = csm_physics::precision::MAX_PARTICLES as u32;
/// Highest multipole order of a level.
pub const MAX_ORDER: u32 = csm_physics::precision::MAX_LEVEL_ORDER as u32;
/// Largest system dimension `N * 3 L (L + 2)` of a level (N = 256 at L = 3 is 11 520, about
/// 9 s per configuration on 2 cores; the cost grows with the square to cube of it).
pub const MAX_DIMENSION: u64 = 16_384;
/// Most configurations of one level, and of a whole job.
pub const MAX_CONFIGS: u32 = 100_000;
/// Most levels in a plan.
pub const MAX_LEVELS: usize = 16;
/// Most configurations of one batch.
pub const MAX_BATCH_SIZE: u32 = 1000;
/// Most batches a job may have.
pub const MAX_BATCHES: u64 = 100_000;
/// Accepted accuracy targets (relative total error).
pub const TARGET_RANGE: (f64, f64) = (0.002, 0.2);
/// The seed of a request that gives none: derived from its state point
/// (`csm_shared::seeds::point_seed`, stream 0), so that identical requests are the same job
/// and the jobs of a grid of state points are independent of each other.
pub fn default_seed(gamma: f64, y: f64, phi: f64) -> u64 {
    csm_shared::seeds::point_seed(gamma, y, phi, 0)
}
/// Ewald tolerance of every periodic solve.
pub const EWALD_TOLERANCE: f64 = csm_physics::multipole::periodic::DEFAULT_TOLERANCE;
/// Longest worker or host name.
pub const MAX_NAME_BYTES: usize = 256;

/// The pilot round of a target plan: at least these base-level configurations and
/// configurations of the order-difference levels (the smallest counts whose standard errors
/// the coverage study checked, `csm coverage`).
pub const TARGET_MIN_CONFIGS: u32 = super::planner::MIN_BASE;
pub const TARGET_MIN_SERIES_CONFIGS: u32 = super::planner::MIN_SERIES;
/// Default cap on the base level's configurations of a target job.
pub const TARGET_DEFAULT_MAX_CONFIGS: u32 = 1024;
/// Accepted CPU-second caps of a target job.
pub const MAX_CPU_SECONDS_RANGE: (f64, f64) = (1.0, 1e7);
/// Highest order the rounds may escalate the order series to when the truncation error alone
/// misses a target (N = 64 at L = 6 is about 5 CPU s per configuration).
pub const ESCALATION_MAX_ORDER: u32 = 6;
/// Most growth of a level in one round: the variances measured on a pilot are themselves
/// uncertain, so a round at most multiplies the counts by this and the next round re-plans.
pub const TARGET_MAX_GROWTH: f64 = 8.0;
/// Margin on the predicted counts of a round (the variance estimates' own scatter).
pub const TARGET_MARGIN: f64 = 1.15;

/// The system dimension `N * 3 L (L + 2)` of a level: N particles' force-multipole blocks
/// (`csm_physics::multipole::basis::block_size`).
pub fn dimension(n: u32, order: u32) -> u64 {
    n as u64 * csm_physics::multipole::basis::block_size(order as usize) as u64
}
