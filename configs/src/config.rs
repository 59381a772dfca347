//! The configuration type and the exact overlap test.

use crate::error::ConfigError;

/// Largest overlap accepted when checking a configuration, in units of b: a pair is rejected
/// when its centre distance is below `2 - OVERLAP_TOLERANCE`.
///
/// Files written by this crate round-trip bit for bit and have every distance >= 2 exactly, so
/// the tolerance only matters for files from elsewhere (rounded coordinates of touching pairs).
pub const OVERLAP_TOLERANCE: f64 = 1e-9;

/// N non-overlapping unit spheres: centres (units of b) and the periodic cube edge.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// Edge of the periodic cube in units of b; `0.0` means an unbounded fluid (no images).
    pub box_length: f64,
    /// Sphere centres in units of b (in `[0, box_length)^3` for generated configurations).
    pub positions: Vec<[f64; 3]>,
}

impl Config {
    /// Number of spheres.
    pub fn n(&self) -> usize {
        self.positions.len()
    }

    /// Whether the spheres live in a periodic cube (`box_length > 0`).
    pub fn is_periodic(&self) -> bool {
        self.box_length > 0.0
    }

    /// Volume fraction `4 pi N / (3 L^3)`, or `None` for an unbounded fluid.
    pub fn volume_fraction(&self) -> Option<f64> {
        self.is_periodic()
            .then(|| crate::geometry::volume_fraction(self.n(), self.box_length))
    }

    /// Checks the hard-sphere constraint `|r_ij| >= 2 - OVERLAP_TOLERANCE` for every pair
    /// (minimum image when periodic) and that a periodic box is at least 2 wide. `source_name`
    /// labels the configuration in the error.
    pub fn check(&self, source_name: &str) -> Result<(), ConfigError> {
        let l = self.box_length;
        if self.is_periodic() && l < 2.0 - OVERLAP_TOLERANCE {
            return Err(ConfigError::BoxTooSmall {
                source_name: source_name.to_string(),
                l,
            });
        }
        if let Some((i, j, d)) = find_overlap(&self.positions, l, OVERLAP_TOLERANCE) {
            return Err(ConfigError::Overlap {
                source_name: source_name.to_string(),
                i,
                j,
                distance: d,
                tolerance: OVERLAP_TOLERANCE,
            });
        }
        Ok(())
    }
}

/// First pair (i < j, in lexicographic order) whose centre distance is below
/// `2 - tolerance`, with that distance. `l = 0` means no periodic images; otherwise the minimum
/// image is taken for arbitrary coordinates (not only those inside the box).
///
/// All N(N-1)/2 pairs are compared: exact, and a few milliseconds for N = 2000.
pub fn find_overlap(positions: &[[f64; 3]], l: f64, tolerance: f64) -> Option<(usize, usize, f64)> {
    let limit = 2.0 - tolerance;
    let limit2 = limit * limit;
    let image = |d: f64| if l > 0.0 { d - l * (d / l).round() } else { d };
    for (i, a) in positions.iter().enumerate() {
        for (j, b) in positions.iter().enumerate().skip(i + 1) {
            let dx = image(a[0] - b[0]);
            let dy = image(a[1] - b[1]);
            let dz = image(a[2] - b[2]);
            let d2 = dx * dx + dy * dy + dz * dz;
            if d2 < limit2 {
                return Some((i, j, d2.sqrt()));
            }
        }
    }
    None
}
