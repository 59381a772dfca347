//! Typed errors of the configuration generator, reader and structure analysis.
use std::path::PathBuf;

/// Everything that can go wrong in this crate. Messages name the offending value and the
/// accepted range so that a user can fix the input without reading the source.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Volume fraction outside `0 < phi <= 0.55` (or not a finite number).
    #[error(
        "volume fraction phi = {phi} is out of range: it must satisfy 0 < phi <= {max} \
         (hard spheres freeze at 0.494; up to {max} only the metastable fluid is generated)"
    )]
    PhiOutOfRange {
        /// The rejected value.
        phi: f64,
        /// The largest accepted value ([`crate::PHI_MAX`]).
        max: f64,
    },
    /// Particle count outside `1..=MAX_GENERATE_N`.
    #[error("particle count N = {n} is out of range: it must be between 1 and {max}")]
    CountOutOfRange {
        /// The rejected value.
        n: usize,
        /// The largest accepted value ([`crate::MAX_GENERATE_N`]).
        max: usize,
    },
    /// The box-shrinking compression did not reach the target density. This happens for a
    /// handful of spheres at high phi, where no (or almost no) non-overlapping arrangement of
    /// that many spheres exists in a periodic cube of that size.
    #[error(
        "could not compress N = {n} spheres to phi = {phi} in a periodic cube: reached only \
         phi = {reached:.4} after {sweeps} sweeps; use more particles or a lower phi"
    )]
    CompressionStalled {
        /// Particle count.
        n: usize,
        /// Target volume fraction.
        phi: f64,
        /// Volume fraction reached.
        reached: f64,
        /// Sweeps spent compressing.
        sweeps: u64,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A configuration file (or text) does not follow the format `N L` then N lines `x y z`.
    #[error("{source_name}, line {line}: {message}")]
    Malformed {
        /// File name (or another label of the text).
        source_name: String,
        /// 1-based line number (0 when the problem is the file as a whole).
        line: usize,
        /// What is wrong and what was expected.
        message: String,
    },
    /// Two spheres overlap by more than [`crate::OVERLAP_TOLERANCE`].
    #[error(
        "{source_name}: spheres {i} and {j} (0-based) overlap: centre distance {distance:.17e} \
         is below the contact distance 2 (units of b) minus the tolerance {tolerance:e}"
    )]
    Overlap {
        /// File name (or another label of the configuration).
        source_name: String,
        /// First sphere.
        i: usize,
        /// Second sphere.
        j: usize,
        /// Their (minimum-image) centre distance.
        distance: f64,
        /// Tolerance applied.
        tolerance: f64,
    },
    /// A periodic box too small for one sphere: it would overlap its own image.
    #[error(
        "{source_name}: box edge L = {l} is below the contact distance 2, so each sphere overlaps \
         its own periodic image (use L = 0 for an unbounded fluid)"
    )]
    BoxTooSmall {
        /// File name (or another label of the configuration).
        source_name: String,
        /// The box edge.
        l: f64,
    },
    /// A structure measurement was asked of data it cannot handle (unbounded fluid, mixed boxes,
    /// bad parameters).
    #[error("structure analysis: {0}")]
    Structure(String),
}
