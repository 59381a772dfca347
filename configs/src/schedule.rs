//! How many sweeps the generator spends equilibrating, from measured autocorrelation times.
//!
//! [`TAU_TABLE`] holds, for N = 256 and the generator's own step-size rule, the integrated
//! autocorrelation times (sweeps) of `S(k_min)` and `S(k_peak)` measured with
//! [`crate::decorrelation::measure_decorrelation`] (run `cargo run --release -p csm-configs
//! --example bench_configs` to re-measure). The values are the measurements rounded up with
//! about 30 % headroom for their statistical error. For other N the `S(k_min)` time is scaled by
//! `(L(N) / L(256))^2 = (N / 256)^(2/3)`, since that mode relaxes by diffusion across the box;
//! the local mode does not depend on N.
//!
//! The generator runs `ceil(EQUILIBRATION_MULTIPLE * tau)` sweeps after tuning, tau the larger
//! of the two (interpolated linearly in phi), and at least [`MIN_EQUILIBRATION_SWEEPS`].

use crate::geometry::cbrt_det;

/// Sweeps per tabulated autocorrelation time spent equilibrating.
pub const EQUILIBRATION_MULTIPLE: f64 = 30.0;

/// What the tests demand: the sweep count is at least this many *re-measured* times.
pub const REQUIRED_MULTIPLE: f64 = 20.0;

/// Floor on the equilibration sweeps (tiny or dilute systems).
pub const MIN_EQUILIBRATION_SWEEPS: u64 = 50;

/// Reference particle count of [`TAU_TABLE`].
pub const TAU_TABLE_N: usize = 256;

/// `(phi, tau of S(k_min), tau of S(k_peak))`, sweeps, at N = 256.
///
/// Measured (40 000 sweeps per phi, seed 7, target acceptance 0.3; relative error about 30 % at
/// the largest times): 0.05: 1.05/1.34, 0.10: 1.25/2.34, 0.15: 14.8/3.3, 0.20: 23.1/3.1,
/// 0.25: 30.6/5.1, 0.30: 51.4/9.5, 0.35: 49.4/24.5, 0.40: 74.7/58.1, 0.45: 80.7/186,
/// 0.50: 172/637, 0.55: 421/(window did not close: tau > ~3000). Below 0.15 the step is capped
/// at L/2 and a move almost re-draws the sphere, hence the jump.
pub const TAU_TABLE: [(f64, f64, f64); 12] = [
    (0.00, 1.0, 1.0),
    (0.05, 2.0, 2.0),
    (0.10, 2.0, 3.0),
    (0.15, 20.0, 5.0),
    (0.20, 30.0, 5.0),
    (0.25, 40.0, 7.0),
    (0.30, 67.0, 13.0),
    (0.35, 67.0, 32.0),
    (0.40, 100.0, 76.0),
    (0.45, 140.0, 240.0),
    (0.50, 225.0, 830.0),
    (0.55, 550.0, 3500.0),
];

fn interpolate(phi: f64, column: impl Fn(&(f64, f64, f64)) -> f64) -> f64 {
    let t = &TAU_TABLE;
    if phi <= t[0].0 {
        return column(&t[0]);
    }
    for w in t.windows(2) {
        if phi <= w[1].0 {
            let s = (phi - w[0].0) / (w[1].0 - w[0].0);
            return column(&w[0]) + s * (column(&w[1]) - column(&w[0]));
        }
    }
    column(&t[t.len() - 1])
}

/// The autocorrelation time (sweeps) the generator assumes for `n` spheres at `phi`.
pub fn tau_model(n: usize, phi: f64) -> f64 {
    let ratio = cbrt_det(n as f64 / TAU_TABLE_N as f64);
    let kmin = interpolate(phi, |r| r.1) * ratio * ratio;
    let kpeak = interpolate(phi, |r| r.2);
    if kmin > kpeak { kmin } else { kpeak }
}

/// Equilibration sweeps (after step tuning) for `n` spheres at `phi`.
pub fn equilibration_sweeps(n: usize, phi: f64) -> u64 {
    ((EQUILIBRATION_MULTIPLE * tau_model(n, phi)).ceil() as u64).max(MIN_EQUILIBRATION_SWEEPS)
}
