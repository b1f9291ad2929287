//! Vector and small-tensor maths on plain arrays (layer 1: used by the mesh, the physics and
//! the simulation; depends on nothing in the crate).

mod tensor;
mod vec;

pub use tensor::*;
pub use vec::*;
