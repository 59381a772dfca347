//! Wire types shared by the csm CLI, server and workers: the only crate that knows the JSON
//! format (and, in `args`, the command-line number parsers of `csm` and `csm-lab`). The physics crate's types are plain numbers; each has a serializable counterpart
//! here, built at the boundary.
//!
//! Conventions of every JSON document:
//! * dimensionless numbers in the units of the physics (b = 1, eta0 = 1) unless a field name
//!   carries an SI unit suffix (`_m`, `_m2_per_s`, `_per_s`, `_pa_s`, `_k`);
//! * an infinite value is written as the string `"inf"` (JSON has no infinity); NaN is never
//!   written: producers must fail instead.

pub mod args;
pub mod extended_f64;
pub mod schema;
pub mod seeds;
pub mod service;
pub mod single_particle;
pub mod solve;

/// Version of the code that produced a document (recorded in every result).
pub const CODE_VERSION: &str = env!("CARGO_PKG_VERSION");
