//! The tabulated pair corrections added to many-body matrices: every pair (and periodic image)
//! closer than the cutoff, its correction turned from the table's z frame to the pair's axis.

use faer::Mat;

use super::PairCorrection;
use crate::multipole::error::SolveError;

/// Adds the two-body corrections of all pairs closer than the cutoff to a `6N x 6N` friction
/// matrix (physical units, particle-major `(F, T)` rows).
/// `images` lists the lattice translations to try for each pair (just `[0, 0, 0]` in
/// unbounded fluid); a particle's own images are corrected too (halved: each such pair is seen
/// from both ends). Returns the number of corrected pairs.
pub fn add_to_friction(
    correction: &PairCorrection,
    positions: &[[f64; 3]],
    images: &[[f64; 3]],
    friction: &mut faer::Mat<f64>,
) -> Result<usize, SolveError> {
    for_each_close_pair(correction.cutoff(), positions, images, |i, j, d, weight| {
        let Some(m) = correction.pair_matrix(d).map_err(|_| touching(i, j, d))? else {
            return Ok(false);
        };
        for (a, pa) in [(0, i), (1, j)] {
            for (b, pb) in [(0, i), (1, j)] {
                for r in 0..6 {
                    for c in 0..6 {
                        friction[(6 * pa + r, 6 * pb + c)] += weight * m[6 * a + r][6 * b + c];
                    }
                }
            }
        }
        Ok(true)
    })
}

fn touching(i: usize, j: usize, d: [f64; 3]) -> SolveError {
    SolveError::TouchingHardSpheres {
        i,
        j,
        distance: (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt(),
    }
}

/// Calls `f(i, j, d, weight)` for every pair `i <= j` and lattice translation in `images` with
/// the partner at `d = r_j + shift - r_i` closer than `cutoff` (a particle and its own image
/// included, with weight 1/2: each such pair is met from both ends); `f` says whether it
/// corrected the pair. Returns the number corrected.
fn for_each_close_pair(
    cutoff: f64,
    positions: &[[f64; 3]],
    images: &[[f64; 3]],
    mut f: impl FnMut(usize, usize, [f64; 3], f64) -> Result<bool, SolveError>,
) -> Result<usize, SolveError> {
    let np = positions.len();
    let rc2 = cutoff * cutoff;
    let mut count = 0;
    for i in 0..np {
        for j in i..np {
            for shift in images {
                let d = [0, 1, 2].map(|k| positions[j][k] + shift[k] - positions[i][k]);
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if r2 >= rc2 || (i == j && r2 == 0.0) {
                    continue;
                }
                if f(i, j, d, if i == j { 0.5 } else { 1.0 })? {
                    count += 1;
                }
            }
        }
    }
    Ok(count)
}

/// Adds the stresslet (grand resistance) corrections of all pairs closer than the cutoff to
/// the blocks of a grand resistance (`uu` 6N x 6N, `ue` 6N x 5N, `ee` 5N x 5N; see
/// [`crate::multipole::solver::GrandResistance`]), images as in [`add_to_friction`].
pub fn add_to_grand(
    correction: &PairCorrection,
    positions: &[[f64; 3]],
    images: &[[f64; 3]],
    uu: &mut Mat<f64>,
    ue: &mut Mat<f64>,
    ee: &mut Mat<f64>,
) -> Result<usize, SolveError> {
    for_each_close_pair(correction.cutoff(), positions, images, |i, j, d, weight| {
        let Some(m) = correction.grand_matrix(d).map_err(|_| touching(i, j, d))? else {
            return Ok(false);
        };
        let (u_of, e_of) = (|a: usize| 6 * a, |a: usize| 12 + 5 * a);
        for (a, pa) in [(0, i), (1, j)] {
            for (b, pb) in [(0, i), (1, j)] {
                for r in 0..6 {
                    for c in 0..6 {
                        uu[(6 * pa + r, 6 * pb + c)] += weight * m[(u_of(a) + r, u_of(b) + c)];
                    }
                    for c in 0..5 {
                        ue[(6 * pa + r, 5 * pb + c)] += weight * m[(u_of(a) + r, e_of(b) + c)];
                    }
                }
                for r in 0..5 {
                    for c in 0..5 {
                        ee[(5 * pa + r, 5 * pb + c)] += weight * m[(e_of(a) + r, e_of(b) + c)];
                    }
                }
            }
        }
        Ok(true)
    })
}

/// The lattice translations that can bring a partner within `cutoff` of a particle in a
/// periodic cube of side `box_length` (positions anywhere in one cell).
pub fn periodic_images(box_length: f64, cutoff: f64) -> Vec<[f64; 3]> {
    let k = 1 + (cutoff / box_length).ceil() as i64;
    let mut out = Vec::new();
    for a in -k..=k {
        for b in -k..=k {
            for c in -k..=k {
                out.push([
                    a as f64 * box_length,
                    b as f64 * box_length,
                    c as f64 * box_length,
                ]);
            }
        }
    }
    out
}
