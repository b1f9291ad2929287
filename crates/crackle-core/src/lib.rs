//! crackle-core: surface crack patterns on triangle meshes, after Iben, *Generating Surface
//! Crack Patterns* (UC Berkeley, 2007). Modules follow the thesis's chapters (DESIGN §2).

pub mod bench;
pub mod element;
pub mod fracture;
pub mod joints;
pub mod mesh;
pub mod params;
pub mod relax;
pub mod result;
pub mod sim;
pub mod stress;
pub mod tensor;
#[doc(hidden)]
pub mod testing;

pub use mesh::{Mesh, MeshError};
pub use params::{ParamError, Params};
pub use result::SimResult;
pub use sim::Simulation;

use std::fmt;

/// Every error the core reports; each message names the problem and what would help.
#[derive(Debug)]
pub enum Error {
    Mesh(MeshError),
    Param(ParamError),
    Input(String),
    Numeric(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Mesh(e) => write!(f, "bad mesh: {e}"),
            Error::Param(e) => write!(f, "{e}"),
            Error::Input(s) | Error::Numeric(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<MeshError> for Error {
    fn from(e: MeshError) -> Self {
        Error::Mesh(e)
    }
}
impl From<ParamError> for Error {
    fn from(e: ParamError) -> Self {
        Error::Param(e)
    }
}
