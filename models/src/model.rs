//! The table of models and the coefficients they predict: names for files and tables, titles,
//! and one entry point, [`Model::predict`], over the closed forms of [`crate::closed_form`].

use crate::closed_form::{
    Prediction, hard_sphere_ah_model, hard_sphere_b_model, hydrodynamic_radius_model,
    stokes_einstein_model,
};
use crate::error::ModelError;
use crate::quantity::Quantity;

/// The models compared, in output order ([`MODELS`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Model {
    /// [`hydrodynamic_radius_model`].
    HydrodynamicRadius,
    /// [`hard_sphere_b_model`].
    HardSphereB,
    /// [`hard_sphere_ah_model`].
    HardSphereAh,
    /// [`stokes_einstein_model`].
    StokesEinstein,
}

/// Every model, in output order.
pub const MODELS: [Model; 4] = [
    Model::HydrodynamicRadius,
    Model::HardSphereB,
    Model::HardSphereAh,
    Model::StokesEinstein,
];

impl Model {
    /// The name in `models.csv` and in file names.
    pub fn slug(self) -> &'static str {
        match self {
            Model::HydrodynamicRadius => "hydrodynamic-radius",
            Model::HardSphereB => "hard-sphere-b",
            Model::HardSphereAh => "hard-sphere-ah",
            Model::StokesEinstein => "stokes-einstein",
        }
    }
    /// A one-line description with its source, for titles.
    pub fn title(self) -> &'static str {
        match self {
            Model::HydrodynamicRadius => {
                "Hydrodynamic-radius (annulus) model, fits of Riest et al. 2015"
            }
            Model::HardSphereB => "Effective hard spheres of radius b",
            Model::HardSphereAh => "Effective hard spheres of radius a_h (phi_h = gamma_h^3 phi)",
            Model::StokesEinstein => "Stokes–Einstein, Dt/D0t = eta0/eta_inf (our eta_inf)",
        }
    }
    /// The quantities the model predicts.
    pub fn quantities(self) -> &'static [Quantity] {
        match self {
            Model::StokesEinstein => &[Quantity::Dt],
            _ => &[Quantity::Dt, Quantity::K, Quantity::Eta],
        }
    }
    /// The model at `(gamma, y, phi)`. Stokes–Einstein needs the precise `eta_inf/eta0` of the
    /// same point (`eta_ours`) and predicts nothing without it; the other models ignore it.
    pub fn predict(
        self,
        gamma: f64,
        y: f64,
        phi: f64,
        eta_ours: Option<f64>,
    ) -> Result<Prediction, ModelError> {
        Ok(match self {
            Model::HydrodynamicRadius => hydrodynamic_radius_model(gamma, y, phi)?,
            Model::HardSphereB => hard_sphere_b_model(gamma, y, phi)?,
            Model::HardSphereAh => hard_sphere_ah_model(gamma, y, phi)?,
            Model::StokesEinstein => eta_ours.map(stokes_einstein_model).unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for q in [Quantity::Dt, Quantity::Dr, Quantity::K, Quantity::Eta] {
            assert_eq!(Quantity::parse(q.name()), Some(q));
        }
        assert_eq!(Quantity::parse("D"), None);
    }

    #[test]
    fn stokes_einstein_needs_our_viscosity() {
        let m = Model::StokesEinstein;
        assert_eq!(m.predict(1.0, 10.0, 0.25, None), Ok(Prediction::default()));
        assert_eq!(m.predict(1.0, 10.0, 0.25, Some(2.0)).unwrap().dt, Some(0.5));
    }

    #[test]
    fn bad_particles_are_errors() {
        for m in MODELS.into_iter().take(3) {
            assert!(matches!(
                m.predict(1.5, 10.0, 0.25, None),
                Err(ModelError::Particle(_))
            ));
            assert!(matches!(
                m.predict(0.5, -1.0, 0.25, None),
                Err(ModelError::Particle(_))
            ));
        }
    }
}
