//! The closed forms the atlas interpolates against. A coefficient is not interpolated itself
//! but as its residual over a baseline that already carries most of its dependence on the
//! particle and on phi, evaluated at the particle's own hydrodynamic radius ratio
//! `Omega_t`; the answer adds back the baseline at the point asked. A baseline need not be
//! exact: the residual's interpolation error is measured by leaving nodes out like any other
//! (`loo`). It only has to follow the particle as the coefficient does, which the leave-out
//! error on the nodes of record judges per coefficient (docs/atlas.md §2):
//!
//! * `Dt`: the hydrodynamic-radius (annulus) model of Riest et al. (2015);
//! * `Dr`: hard spheres at the hydrodynamic volume fraction `Omega_t^3 phi` (second-order
//!   virial series);
//! * `eta_inf`: hard spheres (the Saito form of Riest et al. 2015) at the volume fraction
//!   `([eta] / (5/2)) phi` of the particle's own intrinsic viscosity `[eta]`, so that the
//!   baseline's dilute slope is the particle's exact `[eta]` (files before format 3, which have
//!   no `[eta]` table, use `Omega_t^3 phi`);
//! * `K`: none. The annulus model's K (up to 21 % off, docs/models.md) raised K's leave-out
//!   error at phi = 0.35 above the plain interpolation's.
//!
//! Every baseline is 1 at phi = 0, where every coefficient is exactly 1.
//!
//! How a coefficient's nodes meet its baseline is chosen by the same leave-out measure
//! ([`interpolated_as_ratio`]): `eta_inf` is interpolated as its ratio to the baseline, the
//! others as their difference from it.

use csm_models::{annulus, hard_sphere, hard_sphere_dr};

/// The single-particle ratios a baseline is taken at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ratios {
    /// `Omega_t`, the translational friction relative to a hard sphere of radius b.
    pub omega: f64,
    /// `[eta] / (5/2)`, the intrinsic viscosity relative to a hard sphere's.
    pub viscosity: f64,
}

/// The baseline of coefficient `q` for a particle of single-particle ratios `r` at volume
/// fraction `phi` (1 where there is none).
pub fn baseline(q: &str, r: Ratios, phi: f64) -> f64 {
    let hydrodynamic_phi = r.omega.powi(3) * phi;
    let value = match q {
        "dt" => annulus(r.omega, phi).dt,
        "dr" => Some(hard_sphere_dr(hydrodynamic_phi)),
        "eta" => hard_sphere(r.viscosity * phi).eta,
        _ => None,
    };
    value.unwrap_or(1.0)
}

/// Whether coefficient `q` is interpolated as its ratio to its baseline, `X(P) = B(P) sum_i w_i
/// X_i / B(P_i)`, rather than as its difference from it. Only `eta_inf`: it grows with phi
/// much as its hard-sphere baseline does, and interpolating the ratio lowered its leave-out
/// error at every volume fraction of the 497 nodes of record (by 19 to 81 %:
/// 3.45 % to 2.49 % at phi = 0.45), while the ratio raised Dt's and Dr's (docs/atlas.md §2).
/// Beyond the densest nodes every coefficient is extrapolated as its ratio.
pub fn interpolated_as_ratio(q: &str) -> bool {
    q == "eta"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_baseline_is_one_in_the_dilute_limit_and_hard_spheres_at_omega_one() {
        let at = |omega: f64, viscosity: f64| Ratios { omega, viscosity };
        for q in ["dt", "dr", "k", "eta"] {
            for omega in [0.0, 0.3, 0.8, 1.0] {
                assert_eq!(
                    baseline(q, at(omega, omega), 0.0),
                    1.0,
                    "{q} at omega {omega}"
                );
            }
        }
        let hs = hard_sphere(0.3);
        let sphere = at(1.0, 1.0);
        assert_eq!(baseline("dt", sphere, 0.3), hs.dt.unwrap());
        assert_eq!(baseline("eta", sphere, 0.3), hs.eta.unwrap());
        assert_eq!(baseline("dr", sphere, 0.3), hard_sphere_dr(0.3));
        assert_eq!(baseline("k", at(0.7, 0.4), 0.3), 1.0);
        // eta_inf's dilute slope is the particle's intrinsic viscosity, 2.5 x its ratio.
        let h = 1e-6;
        let slope = (baseline("eta", at(0.7, 0.4), h) - 1.0) / h;
        assert!((slope - 2.5 * 0.4).abs() < 1e-4, "{slope}");
    }
}
