//! Every error the core reports (layer 0: depends on nothing but `params`' own error).

use crate::params::ParamError;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set from outside (the bindings, on Ctrl-C or SIGTERM) to stop a running computation: the
/// core's long loops (relaxation steps, crack events, finishing rounds) poll it and return
/// `Error::Interrupted` within one step.
static STOP: AtomicBool = AtomicBool::new(false);

/// Asks every running computation to stop (see `Error::Interrupted`).
pub fn request_stop() {
    STOP.store(true, Ordering::Relaxed);
}

/// Clears a stop request (before a new computation starts).
pub fn clear_stop() {
    STOP.store(false, Ordering::Relaxed);
}

/// Whether a stop was requested.
#[inline]
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Errors in input meshes: each names the first offending element, the problem and a fix.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshError {
    Empty,
    BadIndex {
        face: usize,
        index: i64,
        vertices: usize,
    },
    NonFinite {
        vertex: usize,
    },
    DegenerateFace {
        face: usize,
    },
    NonManifoldEdge {
        a: usize,
        b: usize,
        faces: usize,
    },
    InconsistentOrientation {
        a: usize,
        b: usize,
    },
    NonManifoldVertex {
        vertex: usize,
    },
    /// A periodic mesh whose two faces at an edge place it with different translations.
    PeriodMismatch {
        a: usize,
        b: usize,
    },
}

impl fmt::Display for MeshError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshError::Empty => write!(f, "the mesh has no triangles"),
            MeshError::BadIndex {
                face,
                index,
                vertices,
            } => write!(
                f,
                "face {face} refers to vertex {index}, but the mesh has {vertices} vertices \
                 (indices must be in 0..{vertices}); check the file's face list"
            ),
            MeshError::NonFinite { vertex } => write!(
                f,
                "vertex {vertex} has a NaN or infinite coordinate; fix or remove it"
            ),
            MeshError::DegenerateFace { face } => write!(
                f,
                "face {face} has zero area (repeated or collinear vertices); remove it or \
                 remesh (--remesh)"
            ),
            MeshError::NonManifoldEdge { a, b, faces } => write!(
                f,
                "edge ({a}, {b}) is shared by {faces} faces (non-manifold: at most 2 allowed); \
                 repair the mesh or remesh it (--remesh)"
            ),
            MeshError::InconsistentOrientation { a, b } => write!(
                f,
                "edge ({a}, {b}) is used twice in the same direction: neighbouring faces have \
                 inconsistent orientation; re-orient the faces (e.g. trimesh's fix_normals)"
            ),
            MeshError::NonManifoldVertex { vertex } => write!(
                f,
                "vertex {vertex} is non-manifold (its faces form more than one fan); split it \
                 or remesh (--remesh)"
            ),
            MeshError::PeriodMismatch { a, b } => write!(
                f,
                "edge ({a}, {b}) of the periodic mesh is placed by its two faces with different \
                 period offsets; give each face corner the translation that keeps the face whole"
            ),
        }
    }
}

impl std::error::Error for MeshError {}

/// Every error the core reports; each message names the problem and what would help.
#[derive(Debug)]
pub enum Error {
    Mesh(MeshError),
    Param(ParamError),
    Input(String),
    Numeric(String),
    /// A stop was requested (`request_stop`) while the computation ran.
    Interrupted,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Mesh(e) => write!(f, "bad mesh: {e}"),
            Error::Param(e) => write!(f, "{e}"),
            Error::Input(s) | Error::Numeric(s) => write!(f, "{s}"),
            Error::Interrupted => write!(f, "interrupted"),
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
