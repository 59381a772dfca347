//! The cost model of a configuration, for batch sizes and the rounds' predictions.

use csm_shared::service::LevelSpec;

/// Estimated seconds of one configuration on 2 cores (fit to N = 27..256, L = 2..3).
pub fn estimated_seconds(n: u32, order: u32) -> f64 {
    // N = 64 at L = 3 (dimension 2880) is the unit.
    let d = super::limits::dimension(n, order) as f64 / 2880.0;
    0.4 * d * d
}

/// Configurations per batch: about 3 s of work, at least 8 batches per level, 1..=32.
pub fn default_batch_size(level: &LevelSpec) -> u32 {
    let seconds = estimated_seconds(level.n, level.order)
        + level
            .reference_order
            .map_or(0.0, |r| estimated_seconds(level.n, r));
    let by_cost = (3.0 / seconds).floor().clamp(1.0, 32.0) as u32;
    by_cost.min(level.configs.div_ceil(8)).max(1)
}
