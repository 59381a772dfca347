//! The atlas: precise transport coefficients stored at nodes over (gamma, y, phi), computed by
//! the job service (`csm atlas build`), and their interpolation with a measured error, so that
//! an answer anywhere in the covered range costs microseconds and says how good it is
//! (docs/atlas.md).

mod atlas;
mod coordinate;
mod file;
mod grid;
mod loo;
mod weights;

pub use atlas::{Atlas, AtlasError};
pub use file::*;
pub use grid::*;
pub use weights::local_weights;
