//! The hydrodynamic function `H(q)` and the structure factor `S(q)` of one periodic
//! configuration, from the translational mobility of force-driven, torque-free particles
//! (docs/hydrodynamic-function.md §1):
//!
//! `H(q) = (1/N) sum_ij q^ . mu_ij^tt . q^ exp(i q . (R_i - R_j)) / mu0`,
//! `S(q) = |sum_i exp(i q . R_i)|^2 / N`,
//!
//! on the wave vectors `q = 2 pi n / L` of the cube, averaged over each shell of equal `|n|^2`.
//! `mu0` is the isolated particle's translational mobility, so the self part `i = j`, averaged
//! over a shell, is `Dt/D0t` of the same solve: a shell is closed under the cube's symmetry
//! group, whose only invariant second-rank tensor is the identity, so `sum q^ q^` over it is
//! `count/3` times the identity.
//!
//! `n` and `-n` give the same real value (`mu` is real and symmetric), so half of the vectors
//! are evaluated. The sum over pairs is the quadratic form `u^H M u` of the `3N x 3N`
//! translational block `M` with `u_i = q^ exp(i q . R_i)`; written as `c^T M c + s^T M s`
//! (the cross terms cancel by symmetry) it is two real matrix products per chunk of vectors.

use csm_configs::structure::half_space;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

use super::solver::Solution;
use crate::single_particle::Coefficients;

/// Most wave vectors per axis (`|n| <= 48`): about 230 000 vectors in half of k-space.
pub const MAX_N_PER_AXIS: f64 = 48.0;

/// Wave vectors evaluated per matrix product.
const CHUNK: usize = 256;

/// One shell of wave vectors of equal `|n|^2`, for one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shell {
    /// `|n|^2` of `q = 2 pi n / L`.
    pub n2: u32,
    /// `|q| b`.
    pub q: f64,
    /// Wave vectors in the shell (`n` and `-n` both counted).
    pub count: u32,
    /// `H(q)` averaged over the shell, relative to the isolated particle's mobility.
    pub h: f64,
    /// Its distinct part `i != j`.
    pub h_distinct: f64,
    /// `S(q)` averaged over the shell.
    pub s: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum HydrodynamicFunctionError {
    #[error("H(q) needs a periodic cube (box length {0})")]
    NotPeriodic(f64),
    #[error("q_max = {q_max} is not a positive finite number")]
    BadQmax { q_max: f64 },
    #[error(
        "q_max = {q_max} gives no wave vector in a cube of edge {box_length} (the smallest |q| b is 2 pi / L = {smallest:.4})"
    )]
    NoWaveVector {
        q_max: f64,
        box_length: f64,
        smallest: f64,
    },
    #[error(
        "q_max = {q_max} needs {n_max:.0} wave vectors per axis in a cube of edge {box_length}; at most {MAX_N_PER_AXIS} are allowed"
    )]
    TooManyWaveVectors {
        q_max: f64,
        box_length: f64,
        n_max: f64,
    },
    #[error("{0} positions for a mobility of {1} particles")]
    Mismatch(usize, usize),
    #[error("H(q) is not finite")]
    NonFinite,
}

/// `|q| b` of the wave vectors `q = 2 pi n / L` with `|n|^2 = n2` in the cube of edge `box_length`.
pub fn wave_number(box_length: f64, n2: u32) -> f64 {
    2.0 * std::f64::consts::PI * (n2 as f64).sqrt() / box_length
}

/// Wave vectors per shell (`n` and `-n` both counted) of every `|n|^2 <= n2_max`.
pub fn shell_counts(n2_max: u32) -> std::collections::BTreeMap<u32, u32> {
    let mut counts = std::collections::BTreeMap::new();
    for n in half_space(n2_max) {
        *counts
            .entry((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) as u32)
            .or_insert(0) += 2;
    }
    counts
}

/// The largest `|n|^2` with `|q| b = 2 pi |n| / L <= q_max`, checked.
pub fn max_n2(box_length: f64, q_max: f64) -> Result<u32, HydrodynamicFunctionError> {
    if !(box_length > 0.0 && box_length.is_finite()) {
        return Err(HydrodynamicFunctionError::NotPeriodic(box_length));
    }
    if !(q_max > 0.0 && q_max.is_finite()) {
        return Err(HydrodynamicFunctionError::BadQmax { q_max });
    }
    let n_max = q_max * box_length / (2.0 * std::f64::consts::PI);
    if n_max < 1.0 {
        return Err(HydrodynamicFunctionError::NoWaveVector {
            q_max,
            box_length,
            smallest: 2.0 * std::f64::consts::PI / box_length,
        });
    }
    if n_max > MAX_N_PER_AXIS {
        return Err(HydrodynamicFunctionError::TooManyWaveVectors {
            q_max,
            box_length,
            n_max,
        });
    }
    // The rounding guard keeps a shell exactly at q_max (e.g. q_max = 2 pi n / L).
    Ok((n_max * n_max * (1.0 + 1e-12)).floor() as u32)
}

/// `H(q)`, its distinct part and `S(q)` per shell `0 < |q| b <= q_max` of one configuration
/// solved in the periodic cube of edge `box_length`.
pub fn shells(
    solution: &Solution,
    positions: &[[f64; 3]],
    box_length: f64,
    coefficients: &Coefficients,
    q_max: f64,
) -> Result<Vec<Shell>, HydrodynamicFunctionError> {
    let n = solution.n_particles;
    if positions.len() != n {
        return Err(HydrodynamicFunctionError::Mismatch(positions.len(), n));
    }
    let n2_max = max_n2(box_length, q_max)?;
    let vectors = half_space(n2_max);
    let m = (n2_max as f64).sqrt().floor() as usize;
    let width = 2 * m + 1;
    let phase = phases(positions, box_length, m);
    let rows = 3 * n;
    let tt = Mat::<f64>::from_fn(rows, rows, |r, c| {
        solution.mobility_at(6 * (r / 3) + r % 3, 6 * (c / 3) + c % 3)
    });
    let mu0 = coefficients.d0t_ratio();
    let mut cos_u = Mat::<f64>::zeros(rows, CHUNK);
    let mut sin_u = Mat::<f64>::zeros(rows, CHUNK);
    let mut product = Mat::<f64>::zeros(rows, CHUNK);
    // Per vector: (n2, H, H_self, S).
    let mut values: Vec<(u32, f64, f64, f64)> = Vec::with_capacity(vectors.len());
    for chunk in vectors.chunks(CHUNK) {
        let width_here = chunk.len();
        let mut s_of_q = Vec::with_capacity(width_here);
        let mut self_part = Vec::with_capacity(width_here);
        for (v, nv) in chunk.iter().enumerate() {
            let norm = ((nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]) as f64).sqrt();
            let unit = nv.map(|k| k as f64 / norm);
            let (mut rho_c, mut rho_s, mut own) = (0.0, 0.0, 0.0);
            for j in 0..n {
                let base = j * 3 * width;
                let ex = phase[base + (nv[0] + m as i32) as usize];
                let ey = phase[base + width + (nv[1] + m as i32) as usize];
                let ez = phase[base + 2 * width + (nv[2] + m as i32) as usize];
                let xy = (ex.0 * ey.0 - ex.1 * ey.1, ex.0 * ey.1 + ex.1 * ey.0);
                let (c, s) = (xy.0 * ez.0 - xy.1 * ez.1, xy.0 * ez.1 + xy.1 * ez.0);
                rho_c += c;
                rho_s += s;
                for a in 0..3 {
                    cos_u[(3 * j + a, v)] = unit[a] * c;
                    sin_u[(3 * j + a, v)] = unit[a] * s;
                    for b in 0..3 {
                        own += unit[a] * unit[b] * tt[(3 * j + a, 3 * j + b)];
                    }
                }
            }
            s_of_q.push((rho_c * rho_c + rho_s * rho_s) / n as f64);
            self_part.push(own);
        }
        let mut total = vec![0.0; width_here];
        for u in [&cos_u, &sin_u] {
            matmul(
                product.as_mut().subcols_mut(0, width_here),
                Accum::Replace,
                tt.as_ref(),
                u.as_ref().subcols(0, width_here),
                1.0,
                Par::Seq,
            );
            for (v, t) in total.iter_mut().enumerate() {
                *t += u
                    .col(v)
                    .iter()
                    .zip(product.col(v).iter())
                    .map(|(a, b)| a * b)
                    .sum::<f64>();
            }
        }
        for (v, nv) in chunk.iter().enumerate() {
            let n2 = (nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]) as u32;
            values.push((
                n2,
                total[v] / (n as f64 * mu0),
                self_part[v] / (n as f64 * mu0),
                s_of_q[v],
            ));
        }
    }
    shell_means(&values, box_length)
}

/// `exp(i 2 pi k x_a / L)`, `k = -m..m`, per particle and axis (`(j * 3 + a) * (2m + 1) + k +
/// m`), each from `sin_cos` directly so that the error does not grow with `k`.
fn phases(positions: &[[f64; 3]], box_length: f64, m: usize) -> Vec<(f64, f64)> {
    let width = 2 * m + 1;
    let two_pi_over_l = 2.0 * std::f64::consts::PI / box_length;
    let mut phase = vec![(0.0f64, 0.0f64); positions.len() * 3 * width];
    for (j, p) in positions.iter().enumerate() {
        for a in 0..3 {
            for (t, k) in (-(m as i64)..=m as i64).enumerate() {
                let (s, c) = (two_pi_over_l * k as f64 * p[a]).sin_cos();
                phase[(j * 3 + a) * width + t] = (c, s);
            }
        }
    }
    phase
}

/// The per-vector values `(n2, H, H_self, S)`, in shell order, averaged per shell.
fn shell_means(
    values: &[(u32, f64, f64, f64)],
    box_length: f64,
) -> Result<Vec<Shell>, HydrodynamicFunctionError> {
    let mut out: Vec<Shell> = Vec::new();
    let mut i = 0;
    while i < values.len() {
        let n2 = values[i].0;
        let end = i + values[i..].iter().take_while(|v| v.0 == n2).count();
        let group = &values[i..end];
        let k = group.len() as f64;
        let mean = |f: fn(&(u32, f64, f64, f64)) -> f64| group.iter().map(f).sum::<f64>() / k;
        let h = mean(|v| v.1);
        let shell = Shell {
            n2,
            q: wave_number(box_length, n2),
            count: 2 * group.len() as u32,
            h,
            h_distinct: h - mean(|v| v.2),
            s: mean(|v| v.3),
        };
        if ![shell.h, shell.h_distinct, shell.s]
            .iter()
            .all(|x| x.is_finite())
        {
            return Err(HydrodynamicFunctionError::NonFinite);
        }
        out.push(shell);
        i = end;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shells_hold_the_lattice_counts() {
        // r_3(n2): representations as a sum of three squares (OEIS A005875).
        let counts = [6, 12, 8, 6, 24, 24, 0, 12, 30];
        let vectors = half_space(9);
        for (n2, expected) in (1..=9).zip(counts) {
            let got = 2 * vectors
                .iter()
                .filter(|n| (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) as u32 == n2)
                .count();
            assert_eq!(got, expected, "n2 = {n2}");
        }
    }

    #[test]
    fn q_max_is_checked() {
        assert!(matches!(
            max_n2(10.0, 0.1),
            Err(HydrodynamicFunctionError::NoWaveVector { .. })
        ));
        assert!(matches!(
            max_n2(10.0, f64::NAN),
            Err(HydrodynamicFunctionError::BadQmax { .. })
        ));
        assert!(matches!(
            max_n2(100.0, 12.0),
            Err(HydrodynamicFunctionError::TooManyWaveVectors { .. })
        ));
        let l = 10.0;
        let q = 2.0 * std::f64::consts::PI * 3.0 / l;
        assert_eq!(max_n2(l, q), Ok(9));
    }
}
