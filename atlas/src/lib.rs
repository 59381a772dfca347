//! The atlas: precise transport coefficients stored at nodes over (gamma, y, phi), computed by
//! the job service (`csm atlas build`), and their interpolation with a measured error, so that
//! an answer anywhere in the covered range costs microseconds and says how good it is
//! (docs/atlas.md).

mod arranged;
mod atlas;
mod baseline;
mod coordinate;
mod error;
mod extrapolation;
mod file;
mod grid;
mod loo;
mod smoothing;
mod weights;

pub use atlas::Atlas;
pub use baseline::{Ratios, baseline, interpolated_as_ratio};
pub use error::AtlasError;
pub use file::*;
pub use grid::*;
pub use smoothing::{FitQuality, LayerSmoothing};
pub use weights::local_weights;
