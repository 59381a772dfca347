//! SI units for the single-particle transport properties.
//!
//! `D0t = kT / (4 pi eta0 A_10 b)` and `D0r = kT / (8 pi eta0 A_11 b^3)` with the
//! dimensionless published coefficients (b = 1); a hard sphere gives Stokes–Einstein
//! `kT/(6 pi eta0 b)` and `kT/(8 pi eta0 b^3)`.

use thiserror::Error;

/// Boltzmann constant, J/K (exact since the 2019 SI).
pub const BOLTZMANN: f64 = 1.380_649e-23;

/// A particle and solvent in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhysicalParticle {
    /// Outer radius b, metres.
    pub b: f64,
    /// Core radius a, metres (0 <= a <= b).
    pub a: f64,
    /// Hydrodynamic penetration depth 1/kappa, metres (0 = impermeable shell; inf = transparent).
    pub penetration_depth: f64,
    /// Solvent viscosity eta0, Pa s.
    pub eta0: f64,
    /// Temperature, K.
    pub temperature: f64,
}

#[derive(Debug, Error, PartialEq)]
pub enum UnitsError {
    #[error("{name} must be a positive finite number, got {value}")]
    NotPositive { name: &'static str, value: f64 },
    #[error("the core radius a = {a} m must lie in [0, b] with b = {b} m")]
    CoreOutsideParticle { a: f64, b: f64 },
    #[error("the penetration depth must be >= 0 (inf allowed), got {0}")]
    BadPenetrationDepth(f64),
}

impl PhysicalParticle {
    /// Checks every field and returns the dimensionless `(gamma, y)`.
    pub fn dimensionless(&self) -> Result<(f64, f64), UnitsError> {
        for (name, value) in [
            ("b", self.b),
            ("eta0", self.eta0),
            ("temperature", self.temperature),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(UnitsError::NotPositive { name, value });
            }
        }
        if !(self.a >= 0.0 && self.a <= self.b) {
            return Err(UnitsError::CoreOutsideParticle {
                a: self.a,
                b: self.b,
            });
        }
        if self.penetration_depth.is_nan() || self.penetration_depth < 0.0 {
            return Err(UnitsError::BadPenetrationDepth(self.penetration_depth));
        }
        let y = self.b / self.penetration_depth; // 0 depth -> inf (hard), inf depth -> 0
        Ok((self.a / self.b, y))
    }

    /// Translational diffusion coefficient, m^2/s, from the published `A_10` (b = 1).
    pub fn d0t(&self, a_10: f64) -> f64 {
        BOLTZMANN * self.temperature / (4.0 * std::f64::consts::PI * self.eta0 * a_10 * self.b)
    }

    /// Rotational diffusion coefficient, 1/s, from the published `A_11` (b = 1).
    pub fn d0r(&self, a_11: f64) -> f64 {
        BOLTZMANN * self.temperature
            / (8.0 * std::f64::consts::PI * self.eta0 * a_11 * self.b.powi(3))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hard_sphere_gives_stokes_einstein() {
        let p = PhysicalParticle {
            b: 1e-7,
            a: 1e-7,
            penetration_depth: 0.0,
            eta0: 1e-3,
            temperature: 300.0,
        };
        let se = BOLTZMANN * 300.0 / (6.0 * std::f64::consts::PI * 1e-3 * 1e-7);
        assert!((p.d0t(1.5) / se - 1.0).abs() < 1e-15);
        let ser = BOLTZMANN * 300.0 / (8.0 * std::f64::consts::PI * 1e-3 * 1e-21);
        assert!((p.d0r(1.0) / ser - 1.0).abs() < 1e-15);
        assert_eq!(p.dimensionless().unwrap(), (1.0, f64::INFINITY));
    }

    #[test]
    fn bad_physical_input_is_named() {
        let ok = PhysicalParticle {
            b: 1e-7,
            a: 5e-8,
            penetration_depth: 1e-8,
            eta0: 1e-3,
            temperature: 300.0,
        };
        assert_eq!(ok.dimensionless().unwrap(), (0.5, 10.0000000000000002));
        let e = PhysicalParticle { a: 2e-7, ..ok }
            .dimensionless()
            .unwrap_err();
        assert!(matches!(e, UnitsError::CoreOutsideParticle { .. }));
        let e = PhysicalParticle {
            eta0: f64::NAN,
            ..ok
        }
        .dimensionless()
        .unwrap_err();
        assert!(matches!(e, UnitsError::NotPositive { name: "eta0", .. }));
        assert!(e.to_string().contains("eta0"));
        let e = PhysicalParticle {
            penetration_depth: -1.0,
            ..ok
        }
        .dimensionless()
        .unwrap_err();
        assert!(matches!(e, UnitsError::BadPenetrationDepth(_)));
    }
}
