//! Mesh surgery: edge splits, crack marking, vertex splitting by fans, opening and merging
//! of cracks (thesis §5, §7.3).
//!
//! Every mutation comes as a check/act pair (`can_split_edge`/`split_edge`,
//! `can_mark_crack`/`mark_crack`, …) and documents its postconditions in the spirit of
//! geometry-central: what it adds (vertices, faces, origins), what keeps its index, what the
//! observer hears. `Mesh::validate` checks the invariants that hold after each of them.

use super::{face_of, next, prev, CrackTag, JointMark, Mesh, MeshObserver, NONE};
use crate::math::{add, cross, dot, lerp, norm, normalize, sub};

/// The links of one half-edge slot (twin, mate, tag, mark, joint mark), moved as a unit by
/// `flip_edge`.
type Links = (u32, u32, CrackTag, bool, JointMark);

/// How far (relative to the edge) the fourth corner may lie off the plane of a flipped edge's
/// first face: rounding only, so a flip never changes the surface.
pub const FLAT_TOLERANCE: f64 = 1e-9;

/// The smallest altitude (twice the area over the longest side) of triangle (a, b, c), and
/// its raw normal (b − a) × (c − a).
pub fn altitude_and_normal(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> (f64, [f64; 3]) {
    let n = cross(&sub(b, a), &sub(c, a));
    let longest = norm(&sub(b, a)).max(norm(&sub(c, b))).max(norm(&sub(a, c)));
    let h = if longest > 0.0 {
        norm(&n) / longest
    } else {
        0.0
    };
    (h, n)
}

impl Mesh {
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
    /// the old ones; every new face gets its parent's attributes through `obs`. Existing
    /// vertices, faces and half-edges keep their indices; new ones are appended.
    ///
    /// Observer: `edge_split` for the new vertex, then `face_split` and `corner_split` for
    /// each new face, and `vertex_copied` for the copy on a crack's other side.
    pub fn split_edge(&mut self, h: u32, t: f64, obs: &mut dyn MeshObserver) -> u32 {
        debug_assert!(self.can_split_edge(h, t));
        let a = self.vert(h);
        let b = self.head(h);
        // In h's face (corner positions: a periodic edge may cross a seam).
        let p = lerp(&self.corner_pos(h), &self.corner_pos(next(h)), t);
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
        // v's translation in this face: where the split point lies here, against pos[v].
        let q = lerp(&self.corner_pos(h), &self.corner_pos(hn), t);
        let ov = self.offset_between(&self.pos[v as usize], &q);
        let (ob, oc) = (self.off[hn as usize], self.off[hp as usize]);
        let f = face_of(h);
        let g = self.n_faces() as u32;
        let g0 = 3 * g;
        let (g1, g2) = (g0 + 1, g0 + 2);
        self.vert.extend_from_slice(&[v, b, c]);
        self.twin.extend_from_slice(&[NONE, NONE, NONE]);
        self.mate.extend_from_slice(&[NONE, NONE, NONE]);
        self.tag.extend_from_slice(&[CrackTag::NONE; 3]);
        self.marked.extend_from_slice(&[false; 3]);
        self.off.extend_from_slice(&[ov, ob, oc]);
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
        self.off[hn as usize] = ov;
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

    /// True if `flip_edge(h, …)` is allowed with altitude floor `min_height`: the two faces are
    /// flat (d within `FLAT_TOLERANCE` × |ab| of the plane of (a, b, c)), h's edge is
    /// interior, unmarked and carries no joint mark (a merged crack of an earlier set keeps its
    /// place, §7.3), the opposite corners c (of h's face) and d (of its twin's) differ and are
    /// not joined already, and both new triangles are oriented like the old pair with every
    /// altitude at least `min_height` (the quad is strictly convex at both ends of the edge).
    pub fn can_flip_edge(&self, h: u32, min_height: f64) -> bool {
        if h as usize >= self.vert.len() {
            return false;
        }
        let g = self.twin(h);
        if g == NONE || self.marked[h as usize] || self.joint(h).is_some() {
            return false;
        }
        let (a, b, c, d) = (
            self.vert(h),
            self.head(h),
            self.vert(prev(h)),
            self.vert(prev(g)),
        );
        if c == d || self.find_halfedge(c, d).is_some() || self.find_halfedge(d, c).is_some() {
            return false;
        }
        // Positions in h's face (d brought over from the twin's: a periodic quad may cross a seam).
        let d_here = add(
            &sub(&self.corner_pos(prev(g)), &self.corner_pos(g)),
            &self.corner_pos(next(h)),
        );
        let p = |v: u32| {
            [(a, h), (b, next(h)), (c, prev(h))]
                .iter()
                .find(|x| x.0 == v)
                .map_or(d_here, |x| self.corner_pos(x.1))
        };
        let (_, n1) = altitude_and_normal(&p(a), &p(b), &p(c));
        let (_, n2) = altitude_and_normal(&p(b), &p(a), &p(d));
        // Flat quads only: the flip then leaves the surface (and every area sum) as it was.
        let side = norm(&sub(&p(b), &p(a)));
        if dot(&normalize(&n1), &sub(&p(d), &p(a))).abs() > FLAT_TOLERANCE * side {
            return false;
        }
        let reference = [n1[0] + n2[0], n1[1] + n2[1], n1[2] + n2[2]];
        [(a, d, c), (b, c, d)].iter().all(|&(x, y, z)| {
            let (alt, n) = altitude_and_normal(&p(x), &p(y), &p(z));
            alt >= min_height && dot(&n, &reference) > 0.0
        })
    }

    /// Replaces the interior edge a–b of half-edge h (face (a, b, c), its twin's face
    /// (b, a, d)) by the edge d–c: h's face becomes (d, c, a) in the slots (h, next h, prev h)
    /// and the twin's face (c, d, b) in the slots (twin, next twin, prev twin); h and its twin
    /// become the new edge d→c / c→d. Positions never move, so this is the "local remeshing"
    /// of Fig. 5.1 (right) that a crack event uses where splitting would leave a cap.
    ///
    /// Precondition: `can_flip_edge(h, _)`. Postconditions: no element added; the two faces
    /// keep their indices and together cover what they covered (the quad is flat, so the surface
    /// and the area sums are unchanged up to rounding); the four
    /// outer edges keep their twins, mates, tags and joint marks (in new slots); every vertex
    /// stays manifold and a boundary vertex's `out` stays its boundary half-edge.
    ///
    /// Observer: `edge_flipped(h, twin, …)` once, with the new corner positions.
    pub fn flip_edge(&mut self, h: u32, obs: &mut dyn MeshObserver) {
        debug_assert!(self.can_flip_edge(h, 0.0));
        let g = self.twin(h);
        let (hn, hp, gn, gp) = (next(h), prev(h), next(g), prev(g));
        let (a, b, c, d) = (self.vert(h), self.vert(hn), self.vert(hp), self.vert(gp));
        // The outer half-edges move slots: c→a hp→hn, a→d gn→hp, d→b gp→gn, b→c hn→gp.
        let moves = [(hp, hn), (gn, hp), (gp, gn), (hn, gp)];
        let saved: Vec<Links> = moves.iter().map(|&(from, _)| self.links(from)).collect();
        for (&(_, to), l) in moves.iter().zip(saved) {
            self.set_links(to, l);
        }
        // Corner translations: each face keeps its own frame, T carries g's into h's.
        let o = |x: u32| self.off[x as usize];
        let (oa, oc, ob2, od2) = (o(h), o(hp), o(g), o(gp));
        let tr = [o(hn)[0] - ob2[0], o(hn)[1] - ob2[1]];
        let offs = [
            (h, [od2[0] + tr[0], od2[1] + tr[1]]),
            (hn, oc),
            (hp, oa),
            (g, [oc[0] - tr[0], oc[1] - tr[1]]),
            (gn, od2),
            (gp, ob2),
        ];
        for (slot, k) in offs {
            self.off[slot as usize] = k;
        }
        for (slot, v) in [(h, d), (hn, c), (hp, a), (g, c), (gn, d), (gp, b)] {
            self.vert[slot as usize] = v;
        }
        for x in [h, g] {
            self.mate[x as usize] = NONE;
            self.tag[x as usize] = CrackTag::NONE;
            self.marked[x as usize] = false;
            self.joint[x as usize] = JointMark::NONE;
        }
        self.link_twins(h, g);
        let fix = |out: &mut u32, old: &[u32], new: u32| {
            if old.contains(out) {
                *out = new;
            }
        };
        fix(&mut self.out[a as usize], &[h, gn], hp);
        fix(&mut self.out[b as usize], &[g, hn], gp);
        fix(&mut self.out[c as usize], &[hp], hn);
        fix(&mut self.out[d as usize], &[gp], gn);
        let (p1, p2) = (self.face_pos(face_of(h)), self.face_pos(face_of(g)));
        obs.edge_flipped(h, g, &p1, &p2);
    }

    fn links(&self, h: u32) -> Links {
        let i = h as usize;
        (
            self.twin[i],
            self.mate[i],
            self.tag[i],
            self.marked[i],
            self.joint[i],
        )
    }

    /// Puts links `l` into slot h and points the partner (twin or mate) back at h.
    fn set_links(&mut self, h: u32, l: Links) {
        let i = h as usize;
        (
            self.twin[i],
            self.mate[i],
            self.tag[i],
            self.marked[i],
            self.joint[i],
        ) = l;
        if l.0 != NONE {
            self.twin[l.0 as usize] = h;
        }
        if l.1 != NONE {
            self.mate[l.1 as usize] = h;
        }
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
    ///
    /// Precondition: `can_mark_crack(h)`. Postconditions: h and its twin are marked and
    /// nothing else changes (no element added, the observer hears nothing); the mesh is not
    /// valid again until `open_marked` has opened the edge.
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
    /// boundary), attributes copied through `obs`. v keeps its index and its first fan; the
    /// copies are appended; no face is added and half-edge numbering is unchanged; nothing
    /// happens if v has no separator (returns no copies).
    ///
    /// Observer: `fan_changed(v)` once (unless nothing happens), then `vertex_copied(v, copy)`
    /// for each copy, before its corners are rewritten.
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
        obs.fan_changed(v);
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
    ///
    /// Postconditions: each listed edge is a pair of mated, unmarked boundary half-edges with
    /// `tag` and its joint mark kept (edges listed twice, or by both half-edges, are opened
    /// once); no vertex or face is added, positions and areas are unchanged; the observer
    /// hears nothing.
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
    /// Precondition: `can_mark_crack` holds for every edge.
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

    /// Sets the joint mark of h's edge (both half-edges: twin or mate).
    ///
    /// Postconditions: both half-edges of the edge carry `j`; topology, tags and positions
    /// are unchanged; the observer hears nothing.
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
    ///
    /// Precondition: `is_crack(h)` and `tag.is_some()`. Postconditions: both sides carry
    /// `tag`; nothing else changes.
    pub fn set_crack_tag(&mut self, h: u32, tag: CrackTag) {
        debug_assert!(self.is_crack(h) && tag.is_some());
        let m = self.mate(h);
        self.tag[h as usize] = tag;
        self.tag[m as usize] = tag;
    }
}
