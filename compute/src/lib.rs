//! What the csm job service computes, apart from how the work is handed out: one
//! configuration solved at a series of multipole orders ([`series`]), a level's configurations
//! as a lease states them ([`level`]), and the disk cache of the exact two-body tables that
//! both build on ([`pair_cache`]). The worker's batch loop (`csm-worker`) and the CLI's local
//! computations (`csm reproduce`, `csm accuracy-cost`, `csm solve`, ...) share this crate, so
//! that a level solved by a worker and by the CLI is the same code and the same bits.

pub mod level;
pub mod pair_cache;
pub mod series;

pub use level::{LevelJob, SolveFailure};
