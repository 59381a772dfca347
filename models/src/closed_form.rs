//! The closed forms: the hydrodynamic radius ratio, the annulus-model virial fits and
//! concentration forms, the Saito viscosity, and the four models built from them.
//!
//! Sources: J. Riest, T. Eckert, W. Richtering and G. Nägele, Soft Matter 11, 2821 (2015) (the
//! fits and concentration forms); G. W. Park and G. Nägele, J. Chem. Phys. 153, 104906 (2020)
//! (their implementation, whose constants these are); B. Cichocki, M. L. Ekiel-Jeżewska and
//! E. Wajnryb, J. Chem. Phys. 111, 3265 (1999) (the hard-sphere `lambda_t`).

use csm_physics::CoreShell;

use crate::error::ModelError;
use crate::quantity::Quantity;

/// What a model predicts at one state point; `None` where the model says nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Prediction {
    /// `Dt/D0t`, relative to the isolated particle's own `D0t`.
    pub dt: Option<f64>,
    /// `Dr/D0r` (none of the models here gives one).
    pub dr: Option<f64>,
    /// `K = U/U0`.
    pub k: Option<f64>,
    /// `eta_inf/eta0`.
    pub eta: Option<f64>,
}

impl Prediction {
    /// The predicted value of `q`, if the model gives one.
    pub fn get(&self, q: Quantity) -> Option<f64> {
        match q {
            Quantity::Dt => self.dt,
            Quantity::Dr => self.dr,
            Quantity::K => self.k,
            Quantity::Eta => self.eta,
        }
    }
}

/// Below this hydrodynamic radius ratio the viscosity fit `lambda_V` is not used: the
/// polynomial [`lambda_v_fit`] stops falling towards zero, has its minimum near
/// `gamma_h = 0.63` and grows again for smaller `gamma_h` (it reaches 75 at `gamma_h = 0`,
/// where the true value is 0), so it is outside the range it was fitted on.
pub const LAMBDA_V_MIN_GAMMA_H: f64 = 0.7;

/// `Omega_t = F / (6 pi eta0 b U)`: the translational friction of the isolated core-shell
/// particle relative to a no-slip sphere of radius b, `= A_10 / A_10^hs = D0t_hs / D0t`. This is
/// the hydrodynamic radius ratio `gamma_h = a_h / b` of the hydrodynamic-radius model: 1 for
/// `y = inf` or `gamma = 1`, `gamma` for `y = 0` (only the core is seen), 0 for `gamma = y = 0`.
pub fn hydrodynamic_ratio(gamma: f64, y: f64) -> Result<f64, ModelError> {
    Ok(single_particle_ratios(gamma, y)?.0)
}

/// `(Omega_t, [eta] / (5/2))` from one single-particle solve: the translational friction
/// ratio ([`hydrodynamic_ratio`]) and the intrinsic viscosity relative to a hard sphere's
/// (1 for `y = inf` or `gamma = 1`, `gamma^3` for `y = 0`), the dilute slope of
/// `eta_inf/eta0` over 5/2.
pub fn single_particle_ratios(gamma: f64, y: f64) -> Result<(f64, f64), ModelError> {
    let particle = CoreShell::new(gamma, y)?;
    let coefficients = particle
        .coefficients(1)
        .map_err(|error| ModelError::Coefficients { gamma, y, error })?;
    Ok((
        coefficients.a10_normalized(),
        coefficients.intrinsic_viscosity() / 2.5,
    ))
}

/// Translational self-diffusion virial coefficient `lambda_t(gamma_h)` of the annulus model:
/// the polynomial fit in `u = 1 - gamma_h` of Riest, Eckert, Richtering & Nägele, Soft Matter
/// 11, 2821 (2015), as used by Park & Nägele, J. Chem. Phys. 153, 104906 (2020). At
/// `gamma_h = 1` it gives the hard-sphere value -1.8315 (Cichocki et al. 1999).
pub fn lambda_t_fit(gamma_h: f64) -> f64 {
    let u = 1.0 - gamma_h;
    -1.8315 + u * (7.820 + u * (-14.231 + u * (14.908 + u * (-9.383 + u * 2.717))))
}

/// Sedimentation virial coefficient `lambda_K(gamma_h)` of the annulus model, fit in
/// `u = 1 - gamma_h` (Riest et al. 2015; Park & Nägele 2020). Hard spheres: -6.5464.
pub fn lambda_k_fit(gamma_h: f64) -> f64 {
    let u = 1.0 - gamma_h;
    -6.5464 + u * (8.592 + u * (-3.901 + u * (2.011 + u * -0.142)))
}

/// Second virial coefficient `lambda_V(gamma_h)` of `eta_inf/eta0 = 1 + (5/2) gamma_h^3 phi +
/// lambda_V phi^2 + ...` for the annulus model, fit in `u = 1 - gamma_h` (Riest et al. 2015;
/// Park & Nägele 2020). Hard spheres: 5.0021. Not used below [`LAMBDA_V_MIN_GAMMA_H`].
pub fn lambda_v_fit(gamma_h: f64) -> f64 {
    let u = 1.0 - gamma_h;
    5.0021 + u * (-39.279 + u * (143.179 + u * (-288.202 + u * 254.581)))
}

/// The concentration form of the self-diffusion fit (Riest et al. 2015):
/// `Dt/D0t = 1 + lambda_t phi (1 + 0.12 phi - 0.70 phi^2)`.
pub fn dt_fit(lambda_t: f64, phi: f64) -> f64 {
    1.0 + lambda_t * phi * (1.0 + 0.12 * phi - 0.70 * phi * phi)
}

/// The concentration form of the sedimentation fit (Riest et al. 2015), with `x = gamma_h phi`:
/// `K = 1 + lambda_K phi (1 - 3.348 x + 7.426 x^2 - 10.034 x^3 + 5.882 x^4)`.
pub fn k_fit(lambda_k: f64, gamma_h: f64, phi: f64) -> f64 {
    let x = gamma_h * phi;
    1.0 + lambda_k * phi * (1.0 + x * (-3.348 + x * (7.426 + x * (-10.034 + x * 5.882))))
}

/// The generalized Saito form of the high-frequency viscosity (Riest et al. 2015):
/// `eta_inf/eta0 = 1 + (5/2) c (1 + S) / (1 - c (1 + S))` with `c = gamma_h^3 phi` the
/// hydrodynamic volume fraction and `S` the Saito function of the model.
pub fn saito_viscosity(c: f64, saito: f64) -> f64 {
    1.0 + 2.5 * c * (1.0 + saito) / (1.0 - c * (1.0 + saito))
}

/// The Saito function of the annulus model at first order in phi, fixed by `lambda_V`:
/// `S = phi (lambda_V / (2.5 gamma_h^3) - gamma_h^3)`, which makes [`saito_viscosity`] exact to
/// `O(phi^2)` (Riest et al. 2015).
pub fn saito_annulus(gamma_h: f64, phi: f64) -> f64 {
    let g3 = gamma_h.powi(3);
    phi * (lambda_v_fit(gamma_h) / (2.5 * g3) - g3)
}

/// The Saito function fitted to hard-sphere multipole data up to third order,
/// `S = phi (1 + 0.95 phi - 2.15 phi^2)` (Park & Nägele's hard-sphere form, after Riest et al.
/// 2015).
pub fn saito_hard_sphere(phi: f64) -> f64 {
    phi * (1.0 + 0.95 * phi - 2.15 * phi * phi)
}

/// Short-time rotational self-diffusion of hard spheres to second order in phi,
/// `Dr/D0r = 1 - 0.631 phi - 0.726 phi^2`, the virial series usually quoted after Cichocki,
/// Ekiel-Jeżewska & Wajnryb, J. Chem. Phys. 111, 3265 (1999) (our own pair integral gives
/// -0.625 for the first coefficient, `csm virial`). Within 0.15 % of the hard-sphere rows of
/// Abade et al., J. Chem. Phys. 136, 104902 (2012) up to phi = 0.35 and 1.3 % below them at
/// 0.45 (tested).
pub fn hard_sphere_dr(phi: f64) -> f64 {
    1.0 - 0.631 * phi - 0.726 * phi * phi
}

/// The annulus model at a given hydrodynamic radius ratio `gamma_h` (see
/// [`hydrodynamic_radius_model`]).
pub fn annulus(gamma_h: f64, phi: f64) -> Prediction {
    let eta = (gamma_h >= LAMBDA_V_MIN_GAMMA_H)
        .then(|| saito_viscosity(gamma_h.powi(3) * phi, saito_annulus(gamma_h, phi)));
    Prediction {
        dt: Some(dt_fit(lambda_t_fit(gamma_h), phi)),
        dr: None,
        k: Some(k_fit(lambda_k_fit(gamma_h), gamma_h, phi)),
        eta,
    }
}

/// Hard spheres at volume fraction `phi`: the annulus fits at `gamma_h = 1` for `Dt` and `K`,
/// and the third-order hard-sphere Saito function for `eta_inf` (Riest et al. 2015; Park &
/// Nägele 2020).
pub fn hard_sphere(phi: f64) -> Prediction {
    Prediction {
        dt: Some(dt_fit(lambda_t_fit(1.0), phi)),
        dr: None,
        k: Some(k_fit(lambda_k_fit(1.0), 1.0, phi)),
        eta: Some(saito_viscosity(phi, saito_hard_sphere(phi))),
    }
}

/// Hydrodynamic-radius (annulus) model with the fits of Riest, Eckert, Richtering & Nägele,
/// Soft Matter 11, 2821 (2015), as implemented by Park & Nägele, J. Chem. Phys. 153, 104906
/// (2020): the core-shell particle is replaced by a no-slip sphere of radius
/// `a_h = gamma_h b`, `gamma_h = Omega_t` ([`hydrodynamic_ratio`]), inside an excluded-volume
/// sphere of radius b. No `Dr`; no `eta_inf` below `gamma_h = 0.7` ([`LAMBDA_V_MIN_GAMMA_H`]).
pub fn hydrodynamic_radius_model(gamma: f64, y: f64, phi: f64) -> Result<Prediction, ModelError> {
    Ok(annulus(hydrodynamic_ratio(gamma, y)?, phi))
}

/// Effective hard spheres of radius b: the hard-sphere values ([`hard_sphere`]) at the same
/// `phi`, whatever the particle (gamma and y are only validated).
pub fn hard_sphere_b_model(gamma: f64, y: f64, phi: f64) -> Result<Prediction, ModelError> {
    CoreShell::new(gamma, y)?;
    Ok(hard_sphere(phi))
}

/// Effective hard spheres of the hydrodynamic radius: the hard-sphere values ([`hard_sphere`])
/// at the hydrodynamic volume fraction `phi_h = gamma_h^3 phi`, `gamma_h = Omega_t`.
pub fn hard_sphere_ah_model(gamma: f64, y: f64, phi: f64) -> Result<Prediction, ModelError> {
    Ok(hard_sphere(hydrodynamic_ratio(gamma, y)?.powi(3) * phi))
}

/// Stokes–Einstein (generalized to the short-time self-diffusion):
/// `Dt/D0t = eta0 / eta_inf`, with `eta_inf/eta0` our precise value at the same point. Only
/// `Dt`.
pub fn stokes_einstein_model(eta_inf: f64) -> Prediction {
    Prediction {
        dt: Some(1.0 / eta_inf),
        ..Prediction::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn omega_t_known_values() {
        let cases = [
            (0.0, 10.0, 0.888012),
            (0.9, 10.0, 0.922654),
            (0.5, f64::INFINITY, 1.0),
            (1.0, 3.0, 1.0),
            (0.6, 0.0, 0.6),
        ];
        for (gamma, y, want) in cases {
            let got = hydrodynamic_ratio(gamma, y).unwrap();
            assert!(
                (got - want).abs() < 5e-7,
                "gamma {gamma}, y {y}: {got} != {want}"
            );
        }
    }

    #[test]
    fn the_hard_sphere_dr_series_follows_the_published_hard_sphere_rows() {
        // Abade et al. (2012), hard spheres (gamma = 1): Dr/D0r at phi 0.05 ... 0.45.
        let data = include_str!("../../tests/data/published-transport-coefficients.csv");
        let mut seen = 0;
        for line in data.lines().filter(|l| l.starts_with("Dr,")) {
            let f: Vec<&str> = line.split(',').collect();
            if f[2] != "1.00" {
                continue;
            }
            let (phi, published): (f64, f64) = (f[3].parse().unwrap(), f[4].parse().unwrap());
            let rel = hard_sphere_dr(phi) / published - 1.0;
            let allowed = if phi <= 0.35 { 1.5e-3 } else { 1.5e-2 };
            assert!(rel.abs() < allowed, "phi {phi}: {rel:+.2e}");
            seen += 1;
        }
        assert!(seen >= 5, "only {seen} hard-sphere Dr rows");
    }

    #[test]
    fn hard_sphere_virial_coefficients() {
        // Cichocki et al. 1999 (Dt), and the sedimentation and viscosity values of the fits.
        assert_eq!(lambda_t_fit(1.0), -1.8315);
        assert_eq!(lambda_k_fit(1.0), -6.5464);
        assert_eq!(lambda_v_fit(1.0), 5.0021);
    }

    #[test]
    fn annulus_at_gamma_one_is_the_hard_sphere_model() {
        for phi in [0.001, 0.003, 0.01, 0.05, 0.15, 0.25, 0.35, 0.45] {
            let hr = hydrodynamic_radius_model(1.0, 10.0, phi).unwrap();
            let hs = hard_sphere_b_model(1.0, 10.0, phi).unwrap();
            assert_eq!(hr.dt, hs.dt);
            assert_eq!(hr.k, hs.k);
            // eta: the annulus model's Saito function is first order in phi (fixed by
            // lambda_V), the hard-sphere one third order; both are 1 + 5/2 phi + ~5 phi^2
            // (lambda_V(1) = 5.0021 against 5), so they part at O(phi^3):
            // a - b = 0.0021 phi^2 + 2.5 (2 (lambda_V(1)/2.5 - 1) - 2 - 0.95) phi^3 + ...
            let (a, b) = (hr.eta.unwrap(), hs.eta.unwrap());
            let second = lambda_v_fit(1.0) - 5.0;
            let third = 2.5 * (2.0 * (lambda_v_fit(1.0) / 2.5 - 1.0) - 2.0 - 0.95);
            if phi <= 0.01 {
                let c3 = (a - b - second * phi * phi) / phi.powi(3);
                assert!((c3 - third).abs() < 0.1, "phi {phi}: {c3} vs {third}");
            }
            // Measured: 1.6 % at phi = 0.25, 2.3 % at 0.35, 0.6 % at 0.45.
            assert!((a - b).abs() < 0.025 * b, "phi {phi}: {a} vs {b}");
            // And the effective-hard-sphere model of the hydrodynamic radius coincides too.
            assert_eq!(hard_sphere_ah_model(1.0, 10.0, phi).unwrap(), hs);
        }
    }

    #[test]
    fn dilute_slopes_are_the_virial_coefficients() {
        let h = 1e-7;
        for gamma_h in [0.0, 0.5, 0.7, 0.888, 0.95, 1.0] {
            let p = annulus(gamma_h, h);
            let dt_slope = (p.dt.unwrap() - 1.0) / h;
            let k_slope = (p.k.unwrap() - 1.0) / h;
            assert!((dt_slope - lambda_t_fit(gamma_h)).abs() < 1e-5);
            assert!((k_slope - lambda_k_fit(gamma_h)).abs() < 1e-5);
            if gamma_h >= LAMBDA_V_MIN_GAMMA_H {
                // eta = 1 + 5/2 gamma_h^3 phi + lambda_V phi^2 + O(phi^3).
                let phi = 1e-4;
                let eta = annulus(gamma_h, phi).eta.unwrap();
                let second = (eta - 1.0 - 2.5 * gamma_h.powi(3) * phi) / (phi * phi);
                assert!((second - lambda_v_fit(gamma_h)).abs() < 1e-2, "{second}");
            } else {
                assert_eq!(p.eta, None);
            }
        }
        let hs = hard_sphere(h);
        assert!(((hs.dt.unwrap() - 1.0) / h + 1.8315).abs() < 1e-5);
    }

    #[test]
    fn coefficient_failures_name_the_particle() {
        let e = ModelError::Coefficients {
            gamma: 0.5,
            y: 1.0,
            error: csm_physics::SingleParticleError::InvalidLmax(0),
        };
        assert!(
            e.to_string()
                .starts_with("single-particle coefficients at gamma = 0.5, y = 1: ")
        );
    }
}
