//! The tabulated pair corrections added to many-body matrices: every pair (and periodic image)
//! closer than the cutoff, its correction turned from the table's z frame to the pair's axis.

use faer::Mat;

use super::PairCorrection;
use crate::multipole::basis::q_tensors;
use crate::multipole::coaxial_pair::GRAND;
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

/// The 22 x 22 rotation taking the z-frame pair quantities to the frame where the pair axis
/// is `d` (unit): `R` on each of the four Cartesian 3-vectors (U, Omega of both particles;
/// proper rotation, so the pseudovectors turn alike) and the real l = 2 representation
/// `D_{k'k} = <Q_k', R Q_k R^T> / <Q_k', Q_k'>` on each particle's five strain slots.
pub fn frame_rotation(d: [f64; 3]) -> Mat<f64> {
    let a = if d[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let ad = a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
    let mut u = [a[0] - ad * d[0], a[1] - ad * d[1], a[2] - ad * d[2]];
    let nu = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    u = u.map(|v| v / nu);
    let v = [
        d[1] * u[2] - d[2] * u[1],
        d[2] * u[0] - d[0] * u[2],
        d[0] * u[1] - d[1] * u[0],
    ];
    // Columns u, v, d: R e_x = u, R e_y = v, R e_z = d.
    let r = [[u[0], v[0], d[0]], [u[1], v[1], d[1]], [u[2], v[2], d[2]]];
    let q = q_tensors();
    let rotate = |m: &[f64; 9]| -> [f64; 9] {
        let mut out = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                let mut acc = 0.0;
                for k in 0..3 {
                    for l in 0..3 {
                        acc += r[i][k] * m[3 * k + l] * r[j][l];
                    }
                }
                out[3 * i + j] = acc;
            }
        }
        out
    };
    let dot = |a: &[f64; 9], b: &[f64; 9]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut dmat = [[0.0; 5]; 5];
    for k in 0..5 {
        let rq = rotate(&q[k]);
        for kp in 0..5 {
            dmat[kp][k] = dot(&q[kp], &rq) / dot(&q[kp], &q[kp]);
        }
    }
    let mut t = Mat::<f64>::zeros(GRAND, GRAND);
    for b in 0..4 {
        for i in 0..3 {
            for j in 0..3 {
                t[(3 * b + i, 3 * b + j)] = r[i][j];
            }
        }
    }
    for p in 0..2 {
        for i in 0..5 {
            for j in 0..5 {
                t[(12 + 5 * p + i, 12 + 5 * p + j)] = dmat[i][j];
            }
        }
    }
    t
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
