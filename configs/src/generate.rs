//! The generator: lattice start, Monte Carlo compression with box shrinking, step tuning,
//! equilibration for a measured number of sweeps.
use crate::config::Config;
use crate::error::ConfigError;
use crate::geometry::{box_edge, volume_fraction};
use crate::mc::Chain;
use crate::rng::config_rng;
use crate::schedule::equilibration_sweeps;

/// Largest accepted volume fraction (metastable fluid).
pub const PHI_MAX: f64 = 0.55;
/// Freezing volume fraction of hard spheres; above it a warning is returned.
pub const PHI_FREEZING: f64 = 0.494;
/// Largest particle count the generator accepts.
pub const MAX_GENERATE_N: usize = 2000;

/// Target acceptance rate of the displacement moves during tuning.
const TARGET_ACCEPTANCE: f64 = 0.3;
/// Lattice spacing of the start, units of b: a 0.2 gap so the first sweeps can move.
const START_SPACING: f64 = 2.2;
/// Largest linear shrink per compression step; keeps the lattice start from being crushed
/// into contact before the first sweeps have disordered it.
const MAX_SHRINK: f64 = 0.99;
/// Relative margin above contact left by a shrink, far above rounding (1e-16).
const SHRINK_MARGIN: f64 = 1e-9;
/// Below this N compression closes only half of the smallest gap per step.
const SMALL_N: usize = 32;
/// Tuning phase: blocks of sweeps, step rescaled after each block, then frozen.
const TUNING_BLOCKS: u64 = 20;
const TUNING_BLOCK_SWEEPS: u64 = 10;

/// What the generator did for one configuration (deterministic: no timings).
#[derive(Clone, Debug, PartialEq)]
pub struct GenerationReport {
    /// Sweeps spent compressing from the lattice start to the target box.
    pub compression_sweeps: u64,
    /// Sweeps spent tuning the step size at the target density.
    pub tuning_sweeps: u64,
    /// Sweeps with the frozen step size ([`crate::schedule::equilibration_sweeps`]).
    pub equilibration_sweeps: u64,
    /// Autocorrelation time (sweeps) behind that count ([`crate::schedule::tau_model`]).
    pub tau_sweeps: f64,
    /// Frozen maximum displacement per component, units of b.
    pub step: f64,
    /// Acceptance rate during the equilibration sweeps.
    pub acceptance: f64,
}

/// One generated configuration with its report and any warnings.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The configuration (periodic, positions in [0, L)^3, all distances >= 2).
    pub config: Config,
    /// What the generator did.
    pub report: GenerationReport,
    /// Warnings for the user (e.g. metastable fluid above the freezing point).
    pub warnings: Vec<String>,
}

/// Checks a request; returns the warnings it deserves.
pub fn check_request(n: usize, phi: f64) -> Result<Vec<String>, ConfigError> {
    if !(phi > 0.0 && phi <= PHI_MAX) {
        return Err(ConfigError::PhiOutOfRange { phi, max: PHI_MAX });
    }
    if !(1..=MAX_GENERATE_N).contains(&n) {
        return Err(ConfigError::CountOutOfRange {
            n,
            max: MAX_GENERATE_N,
        });
    }
    let mut warnings = Vec::new();
    if phi > PHI_FREEZING {
        warnings.push(format!(
            "phi = {phi} is above the hard-sphere freezing point {PHI_FREEZING}: the fluid is \
             metastable and these configurations may start to crystallise"
        ));
    }
    Ok(warnings)
}

/// Configuration `index` of the job with seed `seed`: `n` spheres at volume fraction `phi` in
/// a periodic cube. A pure function of `(seed, index, n, phi)`.
pub fn generate(seed: u64, index: u64, n: usize, phi: f64) -> Result<Generated, ConfigError> {
    let (chain, report, warnings) = equilibrated_chain(seed, index, n, phi)?;
    let box_length = chain.box_length();
    let config = Config {
        box_length,
        positions: chain.into_positions(),
    };
    Ok(Generated {
        config,
        report,
        warnings,
    })
}

/// Like [`generate`] but hands back the Markov chain itself, so that callers (tests,
/// measurements) can continue sampling from the equilibrated state with the same frozen step.
pub fn equilibrated_chain(
    seed: u64,
    index: u64,
    n: usize,
    phi: f64,
) -> Result<(Chain, GenerationReport, Vec<String>), ConfigError> {
    let warnings = check_request(n, phi)?;
    let target = box_edge(n, phi);
    if target < 2.0 * (1.0 + SHRINK_MARGIN) {
        // Only N = 1 above phi = pi/6: the sphere would overlap its own periodic image.
        return Err(ConfigError::CompressionStalled {
            n,
            phi,
            reached: volume_fraction(n, 2.0),
            sweeps: 0,
        });
    }
    let mut chain = Chain::new(
        lattice_start(n, target),
        start_edge(n, target),
        0.5,
        config_rng(seed, index),
    );

    let compression_sweeps = compress(&mut chain, n, phi, target)?;

    // Tuning changes the proposal, so it only runs before the counted equilibration; freezing
    // the step afterwards keeps every later sweep a fixed, balance-preserving kernel.
    for _ in 0..TUNING_BLOCKS {
        let mut accepted = 0;
        for _ in 0..TUNING_BLOCK_SWEEPS {
            accepted += chain.sweep();
        }
        let rate = accepted as f64 / (n as u64 * TUNING_BLOCK_SWEEPS) as f64;
        tune(&mut chain, rate);
    }

    let sweeps = equilibration_sweeps(n, phi);
    let mut accepted = 0u64;
    for _ in 0..sweeps {
        accepted += chain.sweep() as u64;
    }
    // Every accepted move was overlap-free by construction; this guards the compression's
    // rounding argument.
    if n > 1 && chain.min_dist2() < 4.0 {
        return Err(ConfigError::CompressionStalled {
            n,
            phi,
            reached: volume_fraction(n, chain.box_length()),
            sweeps: compression_sweeps,
        });
    }
    let report = GenerationReport {
        compression_sweeps,
        tuning_sweeps: TUNING_BLOCKS * TUNING_BLOCK_SWEEPS,
        equilibration_sweeps: sweeps,
        tau_sweeps: crate::schedule::tau_model(n, phi),
        step: chain.step(),
        acceptance: accepted as f64 / (sweeps * n as u64) as f64,
    };
    Ok((chain, report, warnings))
}

/// Cubic lattice side count: the smallest m with m^3 >= n.
fn lattice_side(n: usize) -> usize {
    let mut m = 1;
    while m * m * m < n {
        m += 1;
    }
    m
}

/// Box edge of the start: the target if its lattice spacing leaves a gap, else a lattice
/// of spacing [`START_SPACING`].
fn start_edge(n: usize, target: f64) -> f64 {
    let m = lattice_side(n) as f64;
    if target / m >= START_SPACING {
        target
    } else {
        START_SPACING * m
    }
}

/// The first n sites (lexicographic order) of the simple cubic lattice filling the start box.
fn lattice_start(n: usize, target: f64) -> Vec<[f64; 3]> {
    let m = lattice_side(n);
    let a = start_edge(n, target) / m as f64;
    (0..n)
        .map(|s| {
            let (ix, iy, iz) = (s / (m * m), (s / m) % m, s % m);
            [
                (ix as f64 + 0.5) * a,
                (iy as f64 + 0.5) * a,
                (iz as f64 + 0.5) * a,
            ]
        })
        .collect()
}

/// Step-size update towards [`TARGET_ACCEPTANCE`], bounded per update and by half the box.
fn tune(chain: &mut Chain, rate: f64) {
    let factor = (rate / TARGET_ACCEPTANCE).clamp(0.5, 1.5);
    let step = (chain.step() * factor).min(0.5 * chain.box_length());
    chain.set_step(step);
}

/// Sweeps, then shrinks the box by the largest factor the closest pair allows, until the
/// target edge is reached. Returns the sweeps used.
fn compress(chain: &mut Chain, n: usize, phi: f64, target: f64) -> Result<u64, ConfigError> {
    // The gap-limited shrink rate scales like 1/N per sweep, so the budget grows with N; a run
    // that exhausts it has met a density this N cannot reach, not a slow case.
    let budget = 20_000 + 40 * n as u64;
    let mut sweeps = 0u64;
    while chain.box_length() > target {
        if sweeps >= budget {
            return Err(ConfigError::CompressionStalled {
                n,
                phi,
                reached: volume_fraction(n, chain.box_length()),
                sweeps,
            });
        }
        let accepted = chain.sweep();
        sweeps += 1;
        tune(chain, accepted as f64 / n as f64);
        let l = chain.box_length();
        let d2 = chain.min_dist2();
        // Scaling every distance by f keeps them >= 2 iff f >= 2 / d_min.
        let mut by_gap = if d2.is_finite() {
            2.0 * (1.0 + SHRINK_MARGIN) / d2.sqrt()
        } else {
            0.0
        };
        if n < SMALL_N && by_gap < 1.0 {
            // Shrinking all the way to contact jams a handful of spheres far below their
            // densest packing; closing only half the gap leaves them room to rearrange.
            by_gap = 0.5 * (1.0 + by_gap);
        }
        let f = if by_gap > MAX_SHRINK {
            by_gap
        } else {
            MAX_SHRINK
        };
        if f >= 1.0 {
            continue;
        }
        let new_l = if l * f <= target { target } else { l * f };
        chain.rescale(new_l);
    }
    Ok(sweeps)
}
