//! crackle-core: surface crack patterns on triangle meshes, after Iben, *Generating Surface
//! Crack Patterns* (UC Berkeley, 2007).
//!
//! Modules form layers; each uses only the layers below it (and its own folder), never one
//! above, and no two files use each other (`tests/layers.rs` checks this):
//!
//! 0. `error`, `params`: the error type and the parameter table (Table 8.1);
//! 1. `math`: vectors, symmetric tensors, eigen-routines;
//! 2. `mesh`: the half-edge mesh, its construction, surgery, validation and queries (§3.3, §5);
//! 3. `physics`: triangle frames and β, forces and the separation tensor, relaxation
//!    (Chapters 3–4);
//! 4. `sim`: the simulation — attributes, queue, crack insertion, outside stress, finishing,
//!    joint sets, result (Chapters 3, 5–7);
//! 5. `bench`, `testing`: machine measurements and test meshes.

pub mod error;
pub mod params;

pub mod math;

pub mod mesh;

pub mod physics;

pub mod sim;

pub mod bench;
#[doc(hidden)]
pub mod testing;

pub use error::Error;
pub use mesh::{Mesh, MeshError};
pub use params::{ParamError, Params};
pub use sim::{SimResult, Simulation};
