//! Equilibrium hard-sphere configurations in a periodic cube, reproducible from
//! `(seed, index, N, phi)`.
//!
//! Units: sphere radius b = 1, so the contact distance is 2 and the cube edge for N spheres at
//! volume fraction phi is `L = (4 pi N / (3 phi))^(1/3)` ([`box_edge`]). Accepted: `1 <= N <=
//! 2000`, `0 < phi <= 0.55`; above the freezing point 0.494 a warning is returned (metastable
//! fluid).
//!
//! # Method
//! 1. Start: the first N sites, in lexicographic (x, y, z) order, of a simple cubic lattice of
//!    `m = ceil(N^(1/3))` sites per side and spacing `max(L/m, 2.2)`.
//! 2. Compression: repeat { one sweep; retune the step; shrink the box and all positions by
//!    `f = max(2 (1 + 1e-9) / d_min, 0.99)` (for N < 32 only half that shrink: `(1 + f) / 2`),
//!    stopping exactly at the target `L` }, where `d_min` is
//!    the smallest minimum-image pair distance. Every state stays overlap-free.
//! 3. Tuning: 20 blocks of 10 sweeps at the target `L`; after each block the step is multiplied
//!    by `clamp(acceptance / 0.3, 0.5, 1.5)` (and capped at `L/2`). Then the step is frozen.
//! 4. Equilibration: [`schedule::equilibration_sweeps`] sweeps, i.e. 30 times the integrated
//!    autocorrelation time of the slowest measured observable (density mode at the smallest
//!    wavevector), tabulated from measurements in [`schedule`] and re-measured by the tests.
//!
//! A sweep ([`Chain::sweep`]) visits spheres 0..N-1 in order; each visit draws three uniforms
//! and proposes `x_a + step (2 u_a - 1)` for a = x, y, z, wrapped into [0, L), accepted iff no
//! other sphere is nearer than 2 (minimum image). Overlaps are found through a cell list with
//! cells of edge >= 2, or all pairs when the box is narrower than three such cells.
//!
//! # Reproducibility (exact derivation)
//! Configuration `k` of a job with seed `s` uses `rand_chacha` 0.9's `ChaCha8Rng` built with
//! `from_seed(key)`, `key = s.to_le_bytes()` followed by 24 zero bytes, then `set_stream(k)`
//! (the 64-bit ChaCha nonce = k, block counter from 0). Draws are `next_u64()` (two consecutive
//! 32-bit keystream words, the first one low), converted to `u = (x >> 11) * 2^-53`.
//! Only IEEE-exact operations (+ - * / sqrt, comparisons) enter the generation — the cube root
//! of `L` is a Newton iteration ([`geometry::cbrt_det`]), no libm calls, no threads — so every
//! machine produces the same bits. Files store shortest round-trip decimals ([`io`]).
//!
//! # Files
//! [`write_config`] / [`read_config`]: first line `N L` (`L = 0`: unbounded fluid), then N lines
//! `x y z`. Reading validates the format, finite numbers, `L >= 2` when periodic, and that no
//! pair is closer than `2 - OVERLAP_TOLERANCE` ([`OVERLAP_TOLERANCE`] = 1e-9, minimum image).

pub mod autocorr;
mod cells;
mod config;
pub mod decorrelation;
mod error;
mod generate;
pub mod geometry;
pub mod io;
mod mc;
pub mod rng;
pub mod schedule;
pub mod structure;
pub mod theory;

pub use config::{Config, OVERLAP_TOLERANCE, find_overlap};
pub use error::ConfigError;
pub use generate::{
    Generated, GenerationReport, MAX_GENERATE_N, PHI_FREEZING, PHI_MAX, check_request,
    equilibrated_chain, generate,
};
pub use geometry::box_edge;
pub use io::{format_config, parse_config, read_config, write_config};
pub use mc::Chain;
