//! Measurement of how fast the Monte Carlo chain forgets its state: the integrated
//! autocorrelation time of two structure-factor observables, in sweeps.
//!
//! * `S(k_min)`: density fluctuation at the smallest wavevector of the box, `k = 2 pi / L`
//!   along each axis (mean of the three). The slowest mode of the fluid: it relaxes by
//!   collective diffusion over the box, so its time grows like `L^2`.
//! * `S(k_peak)`: wavevector near the main peak of `S(k)` (`k b ~ 3.5`), a local-packing mode.
//!
//! This is the measurement behind [`crate::schedule`]; the tests re-run it to check that the
//! generator's sweep count is at least [`crate::schedule::REQUIRED_MULTIPLE`] times the measured
//! time.
use std::f64::consts::PI;

use crate::autocorr::integrated_autocorrelation_time;
use crate::error::ConfigError;
use crate::generate::equilibrated_chain;

/// Mean over the three axes of `|sum_j exp(i 2 pi m x_j,a / L)|^2 / N`: `S(k)` at `k = 2 pi m / L`
/// along x, y and z.
pub fn s_axes(positions: &[[f64; 3]], l: f64, m: u32) -> f64 {
    let k = 2.0 * PI * m as f64 / l;
    let mut total = 0.0;
    for a in 0..3 {
        let (mut re, mut im) = (0.0, 0.0);
        for p in positions {
            let (s, c) = (k * p[a]).sin_cos();
            re += c;
            im += s;
        }
        total += re * re + im * im;
    }
    total / (3.0 * positions.len() as f64)
}

/// Integer wavevector index nearest to `k b = 3.5` (the main peak of S(k)) in a box of edge `l`.
pub fn peak_index(l: f64) -> u32 {
    ((3.5 * l / (2.0 * PI)).round() as u32).max(1)
}

/// Measured decorrelation of an equilibrated chain.
#[derive(Clone, Debug)]
pub struct Decorrelation {
    /// Particle count.
    pub n: usize,
    /// Volume fraction.
    pub phi: f64,
    /// Sweeps recorded (one sample per sweep).
    pub sweeps: usize,
    /// Integrated autocorrelation time of `S(k_min)`, sweeps (`None`: series too short).
    pub tau_kmin: Option<f64>,
    /// Integrated autocorrelation time of `S(k_peak)`, sweeps.
    pub tau_kpeak: Option<f64>,
    /// Mean `S(k_min)` over the run.
    pub mean_s_kmin: f64,
    /// The frozen step size of the chain.
    pub step: f64,
    /// Acceptance rate over the run.
    pub acceptance: f64,
}

impl Decorrelation {
    /// The larger of the two times (`None` if either could not be measured).
    pub fn tau_max(&self) -> Option<f64> {
        Some(self.tau_kmin?.max(self.tau_kpeak?))
    }
}

/// Generates configuration `(seed, 0, n, phi)` and continues its chain for `sweeps` sweeps,
/// recording both observables after every sweep.
pub fn measure_decorrelation(
    seed: u64,
    n: usize,
    phi: f64,
    sweeps: usize,
) -> Result<Decorrelation, ConfigError> {
    let (mut chain, _, _) = equilibrated_chain(seed, 0, n, phi)?;
    let l = chain.box_length();
    let kp = peak_index(l);
    let mut a = Vec::with_capacity(sweeps);
    let mut b = Vec::with_capacity(sweeps);
    let mut accepted = 0usize;
    for _ in 0..sweeps {
        accepted += chain.sweep();
        a.push(s_axes(chain.positions(), l, 1));
        b.push(s_axes(chain.positions(), l, kp));
    }
    Ok(Decorrelation {
        n,
        phi,
        sweeps,
        tau_kmin: integrated_autocorrelation_time(&a),
        tau_kpeak: integrated_autocorrelation_time(&b),
        mean_s_kmin: a.iter().sum::<f64>() / sweeps.max(1) as f64,
        step: chain.step(),
        acceptance: accepted as f64 / (sweeps.max(1) * n) as f64,
    })
}
