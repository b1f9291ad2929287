//! Index-based half-edge mesh for crack surgery (thesis §3.3, §5; DESIGN §2 "Mesh data structure").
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

use std::collections::HashMap;
use std::fmt;

/// Absent index (no twin, no mate, no tag).
pub const NONE: u32 = u32::MAX;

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

/// Joint-set annotation of an edge (thesis §7, DESIGN §3 "Cross-cutting joint sets"): the sets
/// whose cracks ran along it, as a bitmask (bit s = set s), and the iteration at which the
/// lowest of them cracked it. It survives merging (the edge is interior again while a later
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
    /// Vertices were renumbered by `merge_cracks`: old vertex v is now `remap[v]` (copies of
    /// one origin map to one vertex); new vertex i keeps the attributes of old vertex
    /// `kept[i]` (the lowest-numbered copy).
    fn vertices_merged(&mut self, _remap: &[u32], _kept: &[u32]) {}
}

/// An observer that ignores everything (for mesh-only tests).
pub struct NoObserver;
impl MeshObserver for NoObserver {}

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
        }
    }
}

impl std::error::Error for MeshError {}

/// What `from_triangles` changed in the input.
#[derive(Clone, Debug, Default)]
pub struct LoadReport {
    pub merged_vertices: usize,
    pub unreferenced_removed: usize,
    /// Input vertex id → mesh vertex id (`NONE` for unreferenced input vertices).
    pub input_to_mesh: Vec<u32>,
}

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
}

impl Mesh {
    /// Builds a mesh from a triangle soup: merges exactly duplicated vertices, drops
    /// unreferenced ones, and refuses what the method cannot run on (see `MeshError`).
    /// Vertex ids in errors are input ids.
    pub fn from_triangles(
        positions: &[[f64; 3]],
        faces: &[[i64; 3]],
    ) -> Result<(Mesh, LoadReport), MeshError> {
        if faces.is_empty() {
            return Err(MeshError::Empty);
        }
        let nv = positions.len();
        for (i, p) in positions.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(MeshError::NonFinite { vertex: i });
            }
        }
        for (fi, f) in faces.iter().enumerate() {
            for &i in f {
                if i < 0 || i as usize >= nv {
                    return Err(MeshError::BadIndex {
                        face: fi,
                        index: i,
                        vertices: nv,
                    });
                }
            }
        }
        // Merge exact duplicates (bitwise equal coordinates; -0.0 == 0.0).
        let mut report = LoadReport::default();
        let key = |p: &[f64; 3]| p.map(|x| if x == 0.0 { 0u64 } else { x.to_bits() });
        let mut first: HashMap<[u64; 3], usize> = HashMap::with_capacity(nv);
        let mut canon = vec![0usize; nv];
        for (i, p) in positions.iter().enumerate() {
            let c = *first.entry(key(p)).or_insert(i);
            canon[i] = c;
            if c != i {
                report.merged_vertices += 1;
            }
        }
        // Compact: keep referenced canonical vertices in first-use order of input index.
        let mut used = vec![false; nv];
        for f in faces {
            for &i in f {
                used[canon[i as usize]] = true;
            }
        }
        let mut new_id = vec![NONE; nv];
        let mut pos = Vec::new();
        let mut input_id = Vec::new();
        for i in 0..nv {
            if used[i] {
                new_id[i] = pos.len() as u32;
                pos.push(positions[i]);
                input_id.push(i);
            } else if canon[i] == i {
                report.unreferenced_removed += 1;
            }
        }
        let mut vert = Vec::with_capacity(faces.len() * 3);
        for (fi, f) in faces.iter().enumerate() {
            let v = f.map(|i| new_id[canon[i as usize]]);
            if v[0] == v[1] || v[1] == v[2] || v[2] == v[0] {
                return Err(MeshError::DegenerateFace { face: fi });
            }
            let [p0, p1, p2] = v.map(|i| pos[i as usize]);
            let longest = norm2(&sub(&p1, &p0))
                .max(norm2(&sub(&p2, &p1)))
                .max(norm2(&sub(&p0, &p2)));
            if !(tri_area(&p0, &p1, &p2) > 1e-12 * longest) {
                return Err(MeshError::DegenerateFace { face: fi });
            }
            vert.extend_from_slice(&v);
        }
        report.input_to_mesh = (0..nv).map(|i| new_id[canon[i]]).collect();
        let n = pos.len();
        let nh = vert.len();
        let mut twin = vec![NONE; nh];
        let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(nh);
        let mut undirected: HashMap<(u32, u32), u32> = HashMap::with_capacity(nh);
        for h in 0..nh as u32 {
            let a = vert[h as usize];
            let b = vert[next(h) as usize];
            let ia = input_id[a as usize];
            let ib = input_id[b as usize];
            let cnt = undirected.entry((a.min(b), a.max(b))).or_insert(0);
            *cnt += 1;
            if *cnt > 2 {
                return Err(MeshError::NonManifoldEdge {
                    a: ia,
                    b: ib,
                    faces: *cnt as usize,
                });
            }
            if directed.insert((a, b), h).is_some() {
                return Err(MeshError::InconsistentOrientation { a: ia, b: ib });
            }
        }
        for (&(a, b), &h) in directed.iter() {
            if let Some(&g) = directed.get(&(b, a)) {
                twin[h as usize] = g;
            }
        }
        let mut mesh = Mesh {
            origin: (0..n as u32).collect(),
            n_origins: n as u32,
            pos,
            vert,
            twin,
            mate: vec![NONE; nh],
            tag: vec![CrackTag::NONE; nh],
            marked: vec![false; nh],
            joint: vec![JointMark::NONE; nh],
            out: vec![NONE; n],
        };
        // Outgoing half-edges: prefer boundary ones.
        for h in 0..nh as u32 {
            let v = mesh.vert[h as usize] as usize;
            if mesh.out[v] == NONE || mesh.twin[h as usize] == NONE {
                mesh.out[v] = h;
            }
        }
        // Manifold vertices: the walk from `out` must see every corner.
        let mut corners = vec![0u32; n];
        for &v in &mesh.vert {
            corners[v as usize] += 1;
        }
        for v in 0..n as u32 {
            let walked = mesh.outgoing(v).count() as u32;
            if walked != corners[v as usize] {
                return Err(MeshError::NonManifoldVertex {
                    vertex: input_id[v as usize],
                });
            }
        }
        Ok((mesh, report))
    }

    /// Reserves room for this many more faces and vertices, so that a run's growth does not
    /// reallocate (and copy) the arrays in the middle of crack events.
    pub fn reserve(&mut self, faces: usize, vertices: usize) {
        for v in [&mut self.vert, &mut self.twin, &mut self.mate] {
            v.reserve(3 * faces);
        }
        self.tag.reserve(3 * faces);
        self.marked.reserve(3 * faces);
        self.joint.reserve(3 * faces);
        self.pos.reserve(vertices);
        self.origin.reserve(vertices);
        self.out.reserve(vertices);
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
    /// Position of the tail of half-edge (corner) h: geometry is read per corner.
    #[inline]
    pub fn corner_pos(&self, h: u32) -> [f64; 3] {
        self.pos[self.vert[h as usize] as usize]
    }
    pub fn face_pos(&self, f: u32) -> [[f64; 3]; 3] {
        let h = 3 * f;
        [
            self.corner_pos(h),
            self.corner_pos(h + 1),
            self.corner_pos(h + 2),
        ]
    }
    pub fn face_area(&self, f: u32) -> f64 {
        let p = self.face_pos(f);
        tri_area(&p[0], &p[1], &p[2])
    }
    pub fn total_area(&self) -> f64 {
        (0..self.n_faces() as u32).map(|f| self.face_area(f)).sum()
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

    // ---------------------------------------------------------------- mutations

    /// True if `split_edge(h, t)` is allowed: t strictly inside (0, 1).
    pub fn can_split_edge(&self, h: u32, t: f64) -> bool {
        (h as usize) < self.vert.len() && t > 0.0 && t < 1.0 && t.is_finite()
    }

    /// Inserts a vertex on the edge of half-edge h (from a = vert(h) to b = head(h)) at
    /// p = a + t (b − a), splitting the one or two triangles beside it. Returns the new
    /// vertex on h's side.
    ///
    /// Postconditions: one new origin; on an interior edge one new vertex and two new faces,
    /// on an outline edge one new vertex and one new face, on a crack side the mate is split
    /// at the same point too (two new vertex copies of one new origin, two new faces) and
    /// both halves keep the crack tag and are mated. h keeps the a-half. Face areas sum to
    /// the old ones; every new face gets its parent's attributes through `obs`.
    pub fn split_edge(&mut self, h: u32, t: f64, obs: &mut dyn MeshObserver) -> u32 {
        debug_assert!(self.can_split_edge(h, t));
        let a = self.vert(h);
        let b = self.head(h);
        let pa = self.pos[a as usize];
        let pb = self.pos[b as usize];
        let p = lerp(&pa, &pb, t);
        let origin = self.n_origins;
        self.n_origins += 1;
        let nv = self.new_vertex(p, origin);
        obs.edge_split(a, b, t, nv);
        let (tw, mt, tg) = (self.twin(h), self.mate(h), self.tag(h));
        let g = self.split_face_at(h, nv, t, obs); // g = nv→b
        if tw != NONE {
            // The other side shares the new vertex: h' = b→a becomes b→nv, g' starts nv→a.
            let g2 = self.split_face_at(tw, nv, 1.0 - t, obs);
            self.link_twins(h, g2);
            self.link_twins(g, tw);
        } else if mt != NONE {
            // Crack side: split the mate at the same place with a copy of the new vertex.
            let nv2 = self.new_vertex(p, origin);
            obs.vertex_copied(nv, nv2);
            let g2 = self.split_face_at(mt, nv2, 1.0 - t, obs);
            self.link_mates(h, g2, tg);
            self.link_mates(g, mt, tg);
            self.out[nv2 as usize] = g2;
        }
        // On a boundary, the outgoing boundary half-edge of nv is g (nv→b).
        self.out[nv as usize] = g;
        nv
    }

    /// Splits the face of h by a vertex v placed on h at parameter t: the face (a, b, c)
    /// becomes (a, v, c) and a new face (v, b, c) is appended; returns its half-edge v→b
    /// (unlinked: the caller links h and the returned half-edge across the edge; both keep
    /// h's joint mark).
    fn split_face_at(&mut self, h: u32, v: u32, t: f64, obs: &mut dyn MeshObserver) -> u32 {
        let hn = next(h);
        let hp = prev(h);
        let b = self.vert(hn);
        let c = self.vert(hp);
        let f = face_of(h);
        let g = self.n_faces() as u32;
        let g0 = 3 * g;
        let (g1, g2) = (g0 + 1, g0 + 2);
        self.vert.extend_from_slice(&[v, b, c]);
        self.twin.extend_from_slice(&[NONE, NONE, NONE]);
        self.mate.extend_from_slice(&[NONE, NONE, NONE]);
        self.tag.extend_from_slice(&[CrackTag::NONE; 3]);
        self.marked.extend_from_slice(&[false; 3]);
        let jh = self.joint[h as usize];
        self.joint
            .extend_from_slice(&[jh, self.joint[hn as usize], JointMark::NONE]);
        // g1 = b→c takes over hn's links.
        let (tw, mt, tg, mk) = (
            self.twin(hn),
            self.mate(hn),
            self.tag(hn),
            self.marked[hn as usize],
        );
        if tw != NONE {
            self.link_twins(g1, tw);
        }
        if mt != NONE {
            self.link_mates(g1, mt, tg);
        }
        self.marked[g1 as usize] = mk;
        if self.out[b as usize] == hn {
            self.out[b as usize] = g1;
        }
        // hn becomes v→c, interior, twin of g2 = c→v.
        self.vert[hn as usize] = v;
        self.mate[hn as usize] = NONE;
        self.tag[hn as usize] = CrackTag::NONE;
        self.marked[hn as usize] = false;
        self.joint[hn as usize] = JointMark::NONE;
        self.link_twins(hn, g2);
        // h (a→v) and g0 (v→b) are left for the caller; clear h's old links.
        self.twin[h as usize] = NONE;
        self.mate[h as usize] = NONE;
        self.tag[h as usize] = CrackTag::NONE;
        self.marked[h as usize] = false;
        obs.face_split(f, g);
        obs.corner_split(h, t, g);
        g0
    }

    fn new_vertex(&mut self, p: [f64; 3], origin: u32) -> u32 {
        self.pos.push(p);
        self.origin.push(origin);
        self.out.push(NONE);
        (self.pos.len() - 1) as u32
    }

    fn link_twins(&mut self, a: u32, b: u32) {
        self.twin[a as usize] = b;
        self.twin[b as usize] = a;
    }

    fn link_mates(&mut self, a: u32, b: u32, tag: CrackTag) {
        self.twin[a as usize] = NONE;
        self.twin[b as usize] = NONE;
        self.mate[a as usize] = b;
        self.mate[b as usize] = a;
        self.tag[a as usize] = tag;
        self.tag[b as usize] = tag;
    }

    /// True if the edge of h can be marked as a crack edge: it is interior.
    pub fn can_mark_crack(&self, h: u32) -> bool {
        self.twin(h) != NONE
    }

    /// Marks the interior edge of h (both half-edges) to become a crack edge.
    pub fn mark_crack(&mut self, h: u32) {
        debug_assert!(self.can_mark_crack(h));
        let t = self.twin(h);
        self.marked[h as usize] = true;
        self.marked[t as usize] = true;
    }

    /// Gives every fan of triangles around v that is connected through unmarked interior
    /// edges its own vertex copy (same position and origin). Marked edges stay linked until
    /// `open_marked`, so the walk around v still sees the whole ring. Returns the copies made
    /// (v itself keeps the first fan).
    ///
    /// Postconditions: every vertex copy of v has exactly one fan once the marked edges are
    /// opened, `out` of each copy is the first half-edge of its fan (the one that becomes
    /// boundary), attributes copied through `obs`.
    pub fn split_vertex_by_fans(&mut self, v: u32, obs: &mut dyn MeshObserver) -> Vec<u32> {
        let mut ring: Vec<u32> = self.outgoing(v).collect();
        // Separator before ring[i]: the edge of ring[i] itself is shared with the previous
        // face (ring[i] = twin(prev(ring[i-1]))); ring[0] of a boundary vertex starts a fan.
        let sep = |m: &Mesh, h: u32| m.marked[h as usize] || m.twin(h) == NONE;
        let closed = !self.is_boundary(ring[0]);
        if closed {
            // Rotate so the ring starts right after a separator, if there is one.
            if let Some(i) = ring.iter().position(|&h| sep(self, h)) {
                ring.rotate_left(i);
            } else {
                return Vec::new();
            }
        }
        let mut copies = Vec::new();
        let mut current = v;
        self.out[v as usize] = ring[0];
        for (i, &h) in ring.iter().enumerate() {
            if i > 0 && sep(self, h) {
                let c = self.new_vertex(self.pos[v as usize], self.origin[v as usize]);
                obs.vertex_copied(v, c);
                self.out[c as usize] = h;
                copies.push(c);
                current = c;
            }
            self.vert[h as usize] = current;
        }
        copies
    }

    /// Opens every marked edge: its two half-edges become boundary half-edges, mated, with
    /// the given tag. Call after `split_vertex_by_fans` on every endpoint.
    pub fn open_marked(&mut self, marked: &[u32], tag: CrackTag) {
        for &h in marked {
            let t = self.twin(h);
            if t == NONE {
                continue; // already opened (both half-edges were listed)
            }
            self.marked[h as usize] = false;
            self.marked[t as usize] = false;
            self.link_mates(h, t, tag);
        }
    }

    /// Turns the given interior edges into crack edges in one operation: mark them, split
    /// every endpoint by fans, open them. Returns the new vertex copies.
    ///
    /// Postconditions: each edge is a pair of mated boundary half-edges with the tag; every
    /// vertex is manifold (one fan); areas and positions are unchanged.
    pub fn crack_edges(
        &mut self,
        edges: &[u32],
        tag: CrackTag,
        obs: &mut dyn MeshObserver,
    ) -> Vec<u32> {
        let mut ends = Vec::with_capacity(edges.len() * 2);
        for &h in edges {
            self.mark_crack(h);
            ends.push(self.vert(h));
            ends.push(self.head(h));
        }
        ends.sort_unstable();
        ends.dedup();
        let mut copies = Vec::new();
        for v in ends {
            copies.extend(self.split_vertex_by_fans(v, obs));
        }
        self.open_marked(edges, tag);
        copies
    }

    /// Merges every crack (thesis §7.3): each pair of mated crack sides becomes one interior
    /// edge again, annotated with its crack's set (`JointMark::with`), and the vertex copies
    /// of each origin are joined into one (corners rewritten to the lowest-numbered copy,
    /// then the vertex arrays compacted). Returns the remap old vertex → new vertex; `obs`
    /// gets it through `vertices_merged`.
    ///
    /// Postconditions: no crack sides; one vertex per origin; every vertex manifold; faces,
    /// half-edge numbering, positions and areas unchanged; the genus and the outline are the
    /// input's (cracks only ever opened interior edges); relative order of kept vertices kept.
    pub fn merge_cracks(&mut self, obs: &mut dyn MeshObserver) -> Vec<u32> {
        let nh = self.vert.len() as u32;
        let nv = self.pos.len();
        let mut touched = vec![false; nv];
        for h in 0..nh {
            let m = self.mate(h);
            if m == NONE {
                continue;
            }
            touched[self.vert(h) as usize] = true;
            if h < m {
                let j = self.joint(h).with(self.tag(h));
                self.joint[h as usize] = j;
                self.joint[m as usize] = j;
                self.mate[h as usize] = NONE;
                self.mate[m as usize] = NONE;
                self.tag[h as usize] = CrackTag::NONE;
                self.tag[m as usize] = CrackTag::NONE;
                self.link_twins(h, m);
            }
        }
        // Canonical copy per origin: the lowest vertex id.
        let mut first = vec![NONE; self.n_origins as usize];
        for v in 0..nv as u32 {
            let o = self.origin[v as usize] as usize;
            if first[o] == NONE {
                first[o] = v;
            }
        }
        let mut new_id = vec![NONE; nv];
        let mut kept = Vec::with_capacity(nv);
        for v in 0..nv as u32 {
            if first[self.origin[v as usize] as usize] == v {
                new_id[v as usize] = kept.len() as u32;
                kept.push(v);
            }
        }
        let remap: Vec<u32> = (0..nv)
            .map(|v| new_id[first[self.origin[v] as usize] as usize])
            .collect();
        for x in self.vert.iter_mut() {
            *x = remap[*x as usize];
        }
        self.pos = kept.iter().map(|&v| self.pos[v as usize]).collect();
        self.origin = kept.iter().map(|&v| self.origin[v as usize]).collect();
        let mut out: Vec<u32> = kept.iter().map(|&v| self.out[v as usize]).collect();
        // Vertices that were crack vertices get a fresh outgoing half-edge (boundary first).
        let mut redo = vec![false; kept.len()];
        for v in 0..nv {
            if touched[v] {
                redo[remap[v] as usize] = true;
            }
        }
        for (v, o) in out.iter_mut().enumerate() {
            if redo[v] {
                *o = NONE;
            }
        }
        for h in 0..nh {
            let v = self.vert(h) as usize;
            if redo[v] && (out[v] == NONE || self.is_boundary(h)) {
                out[v] = h;
            }
        }
        self.out = out;
        obs.vertices_merged(&remap, &kept);
        remap
    }

    /// Interior edges carrying a joint-set annotation (one half-edge per edge): the merged
    /// cracks of earlier sets, to be re-opened (§7.4).
    pub fn joint_edges(&self) -> Vec<u32> {
        (0..self.vert.len() as u32)
            .filter(|&h| {
                let t = self.twin(h);
                t != NONE && h < t && self.joint(h).is_some()
            })
            .collect()
    }

    /// Sets the joint mark of h's edge (both half-edges: twin or mate).
    pub fn set_joint(&mut self, h: u32, j: JointMark) {
        self.joint[h as usize] = j;
        let o = if self.twin(h) != NONE {
            self.twin(h)
        } else {
            self.mate(h)
        };
        if o != NONE {
            self.joint[o as usize] = j;
        }
    }

    /// Re-tags the crack edge of crack side h (both sides).
    pub fn set_crack_tag(&mut self, h: u32, tag: CrackTag) {
        debug_assert!(self.is_crack(h) && tag.is_some());
        let m = self.mate(h);
        self.tag[h as usize] = tag;
        self.tag[m as usize] = tag;
    }

    /// The surface's own boundary loops (outline half-edges, i.e. boundary half-edges that
    /// are not crack sides), as loops of origins. Crack mouths on the outline split a loop's
    /// vertex into copies, but in origin terms each outline origin has one successor.
    pub fn outline_loops(&self) -> Vec<Vec<u32>> {
        let mut succ: HashMap<u32, u32> = HashMap::new();
        let mut starts = Vec::new();
        for h in 0..self.vert.len() as u32 {
            if self.is_boundary(h) && !self.is_crack(h) {
                let a = self.origin[self.vert(h) as usize];
                let b = self.origin[self.head(h) as usize];
                succ.insert(a, b);
                starts.push(a);
            }
        }
        starts.sort_unstable();
        let mut seen: HashMap<u32, bool> = HashMap::new();
        let mut loops = Vec::new();
        for s in starts {
            if seen.contains_key(&s) {
                continue;
            }
            let mut lp = Vec::new();
            let mut o = s;
            while !seen.contains_key(&o) {
                seen.insert(o, true);
                lp.push(o);
                match succ.get(&o) {
                    Some(&n) => o = n,
                    None => break,
                }
            }
            loops.push(lp);
        }
        loops
    }

    /// Check of every invariant; returns the first violation found.
    pub fn validate(&self) -> Result<(), String> {
        let nh = self.vert.len() as u32;
        let nv = self.pos.len();
        if nh % 3 != 0 {
            return Err("half-edge count not a multiple of 3".into());
        }
        if self.joint.len() != self.vert.len() {
            return Err("per-half-edge arrays out of step".into());
        }
        if self.origin.len() != nv || self.out.len() != nv {
            return Err("per-vertex arrays out of step".into());
        }
        let mut corners = vec![0u32; nv];
        for h in 0..nh {
            let v = self.vert(h) as usize;
            if v >= nv {
                return Err(format!("half-edge {h} points to missing vertex {v}"));
            }
            corners[v] += 1;
            if self.marked[h as usize] {
                return Err(format!("half-edge {h} is still marked"));
            }
            let t = self.twin(h);
            let m = self.mate(h);
            if t != NONE {
                if t >= nh || self.twin(t) != h {
                    return Err(format!("twin of {h} is not symmetric"));
                }
                if self.joint(t) != self.joint(h) {
                    return Err(format!("twins {h}/{t} carry different joint marks"));
                }
                if self.vert(t) != self.head(h) || self.head(t) != self.vert(h) {
                    return Err(format!("twins {h}/{t} do not run opposite ways"));
                }
                if m != NONE || self.tag(h).is_some() {
                    return Err(format!("interior half-edge {h} carries crack data"));
                }
            }
            if m != NONE {
                if t != NONE {
                    return Err(format!("crack side {h} has a twin"));
                }
                if m >= nh || self.mate(m) != h {
                    return Err(format!("mate of {h} is not symmetric"));
                }
                let o = |v: u32| self.origin[v as usize];
                if o(self.vert(m)) != o(self.head(h)) || o(self.head(m)) != o(self.vert(h)) {
                    return Err(format!("crack sides {h}/{m} do not share origins"));
                }
                if self.joint(m) != self.joint(h) {
                    return Err(format!("crack sides {h}/{m} carry different joint marks"));
                }
                if self.tag(h) != self.tag(m) || !self.tag(h).is_some() {
                    return Err(format!("crack sides {h}/{m} have different tags"));
                }
                if face_of(m) == face_of(h) {
                    return Err(format!("crack sides {h}/{m} in one face"));
                }
            } else if self.tag(h).is_some() {
                return Err(format!("half-edge {h} is tagged but not mated"));
            } else if t == NONE && self.joint(h).is_some() {
                return Err(format!("outline half-edge {h} carries a joint mark"));
            }
        }
        for f in 0..self.n_faces() as u32 {
            let [a, b, c] = self.face(f);
            if a == b || b == c || c == a {
                return Err(format!("face {f} repeats a vertex"));
            }
            if !(self.face_area(f) > 0.0) {
                return Err(format!("face {f} has zero area"));
            }
        }
        for v in 0..nv as u32 {
            if corners[v as usize] == 0 {
                return Err(format!("vertex {v} is unreferenced"));
            }
            let o = self.out[v as usize];
            if o == NONE || self.vert(o) != v {
                return Err(format!("vertex {v}: outgoing half-edge is not its own"));
            }
            let walked: Vec<u32> = self.outgoing(v).collect();
            if walked.len() as u32 != corners[v as usize] {
                return Err(format!(
                    "vertex {v} is non-manifold: fan has {} of its {} corners",
                    walked.len(),
                    corners[v as usize]
                ));
            }
            if walked.iter().any(|&h| self.vert(h) != v) {
                return Err(format!("vertex {v}: fan walk reaches another vertex"));
            }
            let has_boundary_out = walked.iter().any(|&h| self.is_boundary(h));
            if has_boundary_out && !self.is_boundary(o) {
                return Err(format!("vertex {v}: boundary vertex whose out is interior"));
            }
            let p = self.pos[v as usize];
            if !p.iter().all(|x| x.is_finite()) {
                return Err(format!("vertex {v} has a non-finite position"));
            }
        }
        // Copies of one origin share a position.
        let mut opos: HashMap<u32, [f64; 3]> = HashMap::new();
        for v in 0..nv {
            let p = self.pos[v];
            if let Some(q) = opos.insert(self.origin[v], p) {
                if q != p {
                    return Err(format!(
                        "copies of origin {} at different places",
                        self.origin[v]
                    ));
                }
            }
        }
        Ok(())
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

// ------------------------------------------------------------------ small vector helpers

#[inline]
pub fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn add(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn scale(a: &[f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub fn norm(a: &[f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn norm2(a: &[f64; 3]) -> f64 {
    dot(a, a)
}
#[inline]
pub fn normalize(a: &[f64; 3]) -> [f64; 3] {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        [0.0; 3]
    }
}
#[inline]
pub fn lerp(a: &[f64; 3], b: &[f64; 3], t: f64) -> [f64; 3] {
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}
#[inline]
pub fn tri_area(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> f64 {
    0.5 * norm(&cross(&sub(b, a), &sub(c, a)))
}
