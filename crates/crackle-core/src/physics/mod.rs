//! The physics of one triangle mesh under stress (layer 3): per-triangle frames and the
//! barycentric basis β (`element`), corner forces and the separation tensor (`stress`),
//! explicit relaxation (`relax`). Depends on `math` only.

pub mod element;
pub mod relax;
pub mod stress;
