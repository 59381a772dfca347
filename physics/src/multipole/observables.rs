//! The per-configuration transport observables of docs/model.md §2, from a solve.

use super::solver::Solution;
use crate::precision::Observables;
use crate::single_particle::Coefficients;

/// Short-time transport properties of one configuration, each relative to the isolated
/// particle, as the precision scheme tallies them:
///
/// * `dt`: `(1/3N) sum_i tr mu_ii^tt / mu0t`;
/// * `dr`: `(1/3N) sum_i tr mu_ii^rr / mu0r`;
/// * `k`: `(1/3N) sum_ij tr mu_ij^tt / mu0t`, the mean velocity under equal forces (in a
///   periodic cube, in the zero-volume-flux frame: the sedimentation coefficient);
/// * `eta`: `eta_inf/eta0 = 1 + (5/2) phi nu`; `None` in unbounded fluid (no volume fraction)
///   or at order 1.
///
/// `phi` is the volume fraction of the periodic cube, `None` in unbounded fluid.
pub fn transport(
    solution: &Solution,
    coefficients: &Coefficients,
    phi: Option<f64>,
) -> Observables<f64> {
    let n = solution.n_particles;
    let (mut st, mut sr, mut ct) = (0.0, 0.0, 0.0);
    for i in 0..n {
        for a in 0..3 {
            st += solution.mobility_at(6 * i + a, 6 * i + a);
            sr += solution.mobility_at(6 * i + 3 + a, 6 * i + 3 + a);
            for j in 0..n {
                ct += solution.mobility_at(6 * i + a, 6 * j + a);
            }
        }
    }
    let norm = 3.0 * n as f64;
    Observables {
        dt: st / norm / coefficients.d0t_ratio(),
        dr: sr / norm / coefficients.d0r_ratio(),
        k: ct / norm / coefficients.d0t_ratio(),
        eta: phi.and_then(|phi| {
            solution
                .viscosity_per_particle
                .map(|nu| 1.0 + 2.5 * phi * nu)
        }),
    }
}
