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
//! * `eta_inf`: hard spheres at `Omega_t^3 phi` (the Saito form of Riest et al. 2015);
//! * `K`: none. The annulus model's K (up to 21 % off, docs/models.md) raised K's leave-out
//!   error at phi = 0.35 above the plain interpolation's.
//!
//! Every baseline is 1 at phi = 0, where every coefficient is exactly 1.

use csm_models::{annulus, hard_sphere, hard_sphere_dr};

/// The baseline of coefficient `q` for a particle of `Omega_t = omega` at volume fraction
/// `phi` (1 where there is none).
pub fn baseline(q: &str, omega: f64, phi: f64) -> f64 {
    let hydrodynamic_phi = omega.powi(3) * phi;
    let value = match q {
        "dt" => annulus(omega, phi).dt,
        "dr" => Some(hard_sphere_dr(hydrodynamic_phi)),
        "eta" => hard_sphere(hydrodynamic_phi).eta,
        _ => None,
    };
    value.unwrap_or(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_baseline_is_one_in_the_dilute_limit_and_hard_spheres_at_omega_one() {
        for q in ["dt", "dr", "k", "eta"] {
            for omega in [0.0, 0.3, 0.8, 1.0] {
                assert_eq!(baseline(q, omega, 0.0), 1.0, "{q} at omega {omega}");
            }
        }
        let hs = hard_sphere(0.3);
        assert_eq!(baseline("dt", 1.0, 0.3), hs.dt.unwrap());
        assert_eq!(baseline("eta", 1.0, 0.3), hs.eta.unwrap());
        assert_eq!(baseline("dr", 1.0, 0.3), hard_sphere_dr(0.3));
        assert_eq!(baseline("k", 0.7, 0.3), 1.0);
    }
}
