//! Index-based half-edge mesh for crack surgery (thesis §3.3, §5).
//!
//! Triangles only, so half-edges are face corners: half-edge `h = 3f + k` runs from corner `k`
//! of face `f` to corner `k + 1`; `next`, `prev` and `face` are arithmetic and only `vert`,
//! `twin` and the crack attributes are stored (a corner table, in geometry-central's spirit of
//! parallel index arrays). Mutations never delete, so no tombstones are needed: `split_edge`
//! rewrites one face in place and appends one, `split_vertex_by_fans` appends vertex copies.
//!
//! A **crack edge** is a pair of boundary half-edges (no twin) that are each other's `mate`
//! and whose vertices share an **origin** (the input vertex or split point they came from).
//! Boundary half-edges without a mate are the surface's own outline.
//!
//! Every mutation documents its postconditions; `validate()` checks all of them and is called
//! after every mutation in tests.
//!
//! Files: this one holds the data structure, its read accessors and the `MeshObserver` hooks;
//! `build` makes a mesh from a triangle soup, `surgery` holds the mutations (each a check/act
//! pair with documented postconditions), `validate` the invariant check, `geometry` the
//! geometric and topological queries.

mod build;
mod geometry;
pub mod nearest;
mod surgery;
pub mod trace;
mod validate;

pub use crate::error::MeshError;
pub use build::{id_map, IdHashSet, IdHasher, IdMap, LoadReport};
pub use geometry::{mean_edge_length, outline_constraint, vertex_normal, Degenerate};
pub use surgery::altitude_and_normal;

/// Absent index (no twin, no mate, no tag).
pub const NONE: u32 = u32::MAX;

/// A face is degenerate when its area is at most this fraction of the median face area
/// (`Mesh::degenerate`; renderers, remeshers and FEM tools fail on such faces).
pub const DEGENERATE_AREA: f64 = 1e-10;
/// An edge is degenerate (vanishing) when it is at most this fraction of the median edge.
pub const DEGENERATE_EDGE: f64 = 1e-6;

/// Which crack (joint set and iteration) a crack half-edge belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CrackTag {
    pub set: u32,
    pub iteration: u32,
}

impl CrackTag {
    pub const NONE: CrackTag = CrackTag {
        set: NONE,
        iteration: NONE,
    };
    pub fn is_some(&self) -> bool {
        self.set != NONE
    }
}

/// Joint-set annotation of an edge (thesis §7.2–7.4): the sets whose cracks ran along it, as
/// a bitmask (bit s = set s), and the iteration at which the lowest of them cracked it. The
/// thesis keeps ordered lists of duplicated vertices per merged crack; a mask on the edge
/// records the same history and lets a later set crack along the same edge
/// (docs/thesis-notes.md, "Joint sets (§7)"). It survives merging (the edge is interior again while a later
/// set runs), passes to both halves when the edge is split, and stays on crack sides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct JointMark {
    pub mask: u32,
    pub iteration: u32,
}

impl JointMark {
    pub const NONE: JointMark = JointMark {
        mask: 0,
        iteration: 0,
    };
    pub fn is_some(&self) -> bool {
        self.mask != 0
    }
    /// The lowest set in the mask (`NONE` if empty).
    pub fn lowest_set(&self) -> u32 {
        if self.mask == 0 {
            NONE
        } else {
            self.mask.trailing_zeros()
        }
    }
    /// The crack tag of the lowest set (`CrackTag::NONE` if empty).
    pub fn tag(&self) -> CrackTag {
        if self.mask == 0 {
            CrackTag::NONE
        } else {
            CrackTag {
                set: self.lowest_set(),
                iteration: self.iteration,
            }
        }
    }
    /// This mark with a crack of `tag` added (the iteration follows the lowest set).
    pub fn with(self, tag: CrackTag) -> JointMark {
        if !tag.is_some() || tag.set >= 32 {
            return self;
        }
        let mask = self.mask | 1 << tag.set;
        let iteration = if self.mask == 0 || tag.set < self.lowest_set() {
            tag.iteration
        } else {
            self.iteration
        };
        JointMark { mask, iteration }
    }
}

/// Receives attribute events so that per-face and per-vertex data (stress, basis, residual,
/// displacement, …) grow with the mesh and stay valid through mutation.
pub trait MeshObserver {
    /// Face `child` was cut from `parent` (both now cover what `parent` covered).
    fn face_split(&mut self, _parent: u32, _child: u32) {}
    /// Per-corner data (called right after `face_split`): the face of half-edge h, (a, b, c)
    /// with a = vert(h), was cut at parameter t from a along h; its corner `next(h)` is now
    /// the new vertex v, and `child` holds the corners (v, b, c) in that order.
    fn corner_split(&mut self, _h: u32, _t: f64, _child: u32) {}
    /// Vertex `new` was inserted on edge (a, b) at parameter t from a.
    fn edge_split(&mut self, _a: u32, _b: u32, _t: f64, _new: u32) {}
    /// Vertex `copy` was split off `src` (same origin and position).
    fn vertex_copied(&mut self, _src: u32, _copy: u32) {}
    /// Vertex v's fan is about to be rewritten by `split_vertex_by_fans` (its corners may go
    /// to copies, its outgoing half-edge and boundary status change), whether or not copies
    /// are made.
    fn fan_changed(&mut self, _v: u32) {}
    /// The edge between faces `h / 3` and `g / 3` was flipped (`Mesh::flip_edge`): h's face
    /// is now (d, c, a) with corner positions `p1`, g's face (c, d, b) with `p2`. Corner
    /// slots h, next h, prev h took the corners of d (from prev g), c (prev h), a (h); slots
    /// g, next g, prev g those of c (prev h), d (prev g), b (g) — before the flip.
    fn edge_flipped(&mut self, _h: u32, _g: u32, _p1: &[[f64; 3]; 3], _p2: &[[f64; 3]; 3]) {}
    /// Vertices were renumbered by `merge_cracks`: old vertex v is now `remap[v]` (copies of
    /// one origin map to one vertex); new vertex i keeps the attributes of old vertex
    /// `kept[i]` (the lowest-numbered copy).
    fn vertices_merged(&mut self, _remap: &[u32], _kept: &[u32]) {}
}

/// An observer that ignores everything (for mesh-only tests).
pub struct NoObserver;
impl MeshObserver for NoObserver {}

#[inline]
pub fn next(h: u32) -> u32 {
    if h % 3 == 2 {
        h - 2
    } else {
        h + 1
    }
}
#[inline]
pub fn prev(h: u32) -> u32 {
    if h % 3 == 0 {
        h + 2
    } else {
        h - 1
    }
}
#[inline]
pub fn face_of(h: u32) -> u32 {
    h / 3
}

#[derive(Clone, Debug)]
pub struct Mesh {
    /// Per vertex: position (never moves during a simulation).
    pub pos: Vec<[f64; 3]>,
    /// Per vertex: the node (origin) it is a copy of.
    pub origin: Vec<u32>,
    /// Number of origins (nodes) ever created.
    pub n_origins: u32,
    /// Per half-edge (= corner): its tail vertex. Faces are `vert[3f..3f+3]`.
    vert: Vec<u32>,
    /// Per half-edge: opposite half-edge, `NONE` on boundaries.
    twin: Vec<u32>,
    /// Per half-edge: the other side of a crack edge, `NONE` if not a crack side.
    mate: Vec<u32>,
    /// Per half-edge: crack tag of crack sides.
    tag: Vec<CrackTag>,
    /// Per half-edge: marked to become a crack edge by the next `open_marked`.
    marked: Vec<bool>,
    /// Per half-edge: joint-set annotation (§7), equal on twins and on mates.
    joint: Vec<JointMark>,
    /// Per vertex: one outgoing half-edge; for boundary vertices the outgoing boundary one,
    /// so that a CCW walk from it visits the whole fan.
    out: Vec<u32>,
    /// Per half-edge (= corner): the translation, in periods, of its corner from the vertex
    /// position: the corner lies at `pos[vert] + off · period` (all zero unless periodic).
    off: Vec<[i32; 2]>,
    /// The periods in x and y of a periodic (flat torus) domain; `[0, 0]` if not periodic.
    period: [f64; 2],
}

impl Mesh {
    /// Reserves room for this many more faces and vertices, so that a run's growth does not
    /// reallocate (and copy) the arrays in the middle of crack events.
    pub fn reserve(&mut self, faces: usize, vertices: usize) {
        for v in [&mut self.vert, &mut self.twin, &mut self.mate] {
            v.reserve(3 * faces);
        }
        self.tag.reserve(3 * faces);
        self.marked.reserve(3 * faces);
        self.joint.reserve(3 * faces);
        self.off.reserve(3 * faces);
        self.pos.reserve(vertices);
        self.origin.reserve(vertices);
        self.out.reserve(vertices);
    }

    /// True for a periodic domain (opposite sides of a rectangle identified).
    pub fn is_periodic(&self) -> bool {
        self.period != [0.0, 0.0]
    }
    /// The periods `[Px, Py]` (`[0, 0]` if not periodic).
    pub fn period(&self) -> [f64; 2] {
        self.period
    }
    /// Corner h's translation from its vertex, in periods.
    #[inline]
    pub fn corner_offset(&self, h: u32) -> [i32; 2] {
        self.off[h as usize]
    }
    /// Scales positions and periods by `s` (simulation units).
    pub fn scale_by(&mut self, s: f64) {
        for p in self.pos.iter_mut() {
            *p = p.map(|x| x * s);
        }
        self.period = self.period.map(|x| x * s);
    }

    pub fn n_vertices(&self) -> usize {
        self.pos.len()
    }
    pub fn n_faces(&self) -> usize {
        self.vert.len() / 3
    }
    pub fn n_halfedges(&self) -> usize {
        self.vert.len()
    }
    /// Corner vertex array, three per face (CCW), contiguous.
    pub fn face_vertices(&self) -> &[u32] {
        &self.vert
    }
    pub fn face(&self, f: u32) -> [u32; 3] {
        let i = 3 * f as usize;
        [self.vert[i], self.vert[i + 1], self.vert[i + 2]]
    }
    #[inline]
    pub fn vert(&self, h: u32) -> u32 {
        self.vert[h as usize]
    }
    /// Head vertex of half-edge h.
    #[inline]
    pub fn head(&self, h: u32) -> u32 {
        self.vert[next(h) as usize]
    }
    #[inline]
    pub fn twin(&self, h: u32) -> u32 {
        self.twin[h as usize]
    }
    #[inline]
    pub fn mate(&self, h: u32) -> u32 {
        self.mate[h as usize]
    }
    #[inline]
    pub fn tag(&self, h: u32) -> CrackTag {
        self.tag[h as usize]
    }
    /// Joint-set annotation of h's edge (§7).
    #[inline]
    pub fn joint(&self, h: u32) -> JointMark {
        self.joint[h as usize]
    }
    #[inline]
    pub fn is_boundary(&self, h: u32) -> bool {
        self.twin[h as usize] == NONE
    }
    #[inline]
    pub fn is_crack(&self, h: u32) -> bool {
        self.mate[h as usize] != NONE
    }
    /// One outgoing half-edge of v (the boundary one where v is on a boundary).
    pub fn out_halfedge(&self, v: u32) -> u32 {
        self.out[v as usize]
    }
    /// True if v lies on a boundary (outline or crack).
    pub fn is_boundary_vertex(&self, v: u32) -> bool {
        self.is_boundary(self.out[v as usize])
    }

    /// Outgoing half-edges of v in CCW order, starting from `out[v]` (for boundary vertices
    /// the outgoing boundary half-edge, so the walk ends at the incoming boundary one).
    pub fn outgoing(&self, v: u32) -> Outgoing<'_> {
        let start = self.out[v as usize];
        Outgoing {
            mesh: self,
            start,
            cur: start,
        }
    }

    /// Half-edge from a to b, if any (a local search around a).
    pub fn find_halfedge(&self, a: u32, b: u32) -> Option<u32> {
        self.outgoing(a).find(|&h| self.head(h) == b)
    }
}

/// CCW walk over the outgoing half-edges of a vertex.
pub struct Outgoing<'a> {
    mesh: &'a Mesh,
    start: u32,
    cur: u32,
}

impl Iterator for Outgoing<'_> {
    type Item = u32;
    fn next(&mut self) -> Option<u32> {
        if self.cur == NONE {
            return None;
        }
        let h = self.cur;
        let t = self.mesh.twin(prev(h));
        self.cur = if t == NONE || t == self.start {
            NONE
        } else {
            t
        };
        Some(h)
    }
}
