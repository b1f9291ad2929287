//! Geometric and topological queries on a mesh: corner positions, areas, vertex normals,
//! edge lengths, outline loops, annotated edges.

use super::{Mesh, DEGENERATE_AREA, DEGENERATE_EDGE, NONE};
use crate::math::{cross, norm, normalize, sub, tri_area};
use std::collections::HashMap;

impl Mesh {
    /// Position of the tail of half-edge (corner) h: geometry is read per corner.
    #[inline]
    pub fn corner_pos(&self, h: u32) -> [f64; 3] {
        let p = self.pos[self.vert[h as usize] as usize];
        let k = self.off[h as usize];
        if k == [0, 0] {
            return p;
        }
        [
            p[0] + k[0] as f64 * self.period[0],
            p[1] + k[1] as f64 * self.period[1],
            p[2],
        ]
    }
    /// The offset (in periods) that carries position `p` nearest to `q`: `q − p` rounded to
    /// whole periods (zero if not periodic).
    pub fn offset_between(&self, p: &[f64; 3], q: &[f64; 3]) -> [i32; 2] {
        let r = |i: usize| {
            if self.period[i] > 0.0 {
                ((q[i] - p[i]) / self.period[i]).round() as i32
            } else {
                0
            }
        };
        [r(0), r(1)]
    }
    /// `q − p` by the shortest way: the difference less whole periods (the nearest image of
    /// q to p; plain `q − p` if not periodic).
    pub fn delta_between(&self, p: &[f64; 3], q: &[f64; 3]) -> [f64; 3] {
        let k = self.offset_between(p, q);
        [
            q[0] - p[0] - k[0] as f64 * self.period[0],
            q[1] - p[1] - k[1] as f64 * self.period[1],
            q[2] - p[2],
        ]
    }
    /// The edge vector of half-edge h, tail to head, in its own face.
    pub fn edge_vector(&self, h: u32) -> [f64; 3] {
        sub(&self.corner_pos(super::next(h)), &self.corner_pos(h))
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
}

/// Degenerate elements of a mesh (`Mesh::degenerate`): faces with area at most
/// `DEGENERATE_AREA` × the median face area, edges (each counted once, crack sides apart)
/// at most `DEGENERATE_EDGE` × the median edge, and the first of each.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Degenerate {
    pub faces: usize,
    pub edges: usize,
    pub first_face: Option<u32>,
    /// The first vanishing edge, as one of its half-edges.
    pub first_edge: Option<u32>,
    pub median_area: f64,
    pub median_edge: f64,
}

impl Degenerate {
    pub fn is_clean(&self) -> bool {
        self.faces == 0 && self.edges == 0
    }
}

fn median(mut x: Vec<f64>) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let k = x.len() / 2;
    *x.select_nth_unstable_by(k, f64::total_cmp).1
}

impl Mesh {
    /// Counts the degenerate faces and vanishing edges (see `Degenerate`).
    pub fn degenerate(&self) -> Degenerate {
        let areas: Vec<f64> = (0..self.n_faces() as u32)
            .map(|f| self.face_area(f))
            .collect();
        let edges: Vec<u32> = (0..self.n_halfedges() as u32)
            .filter(|&h| self.twin(h) == NONE || h < self.twin(h))
            .collect();
        let len = |h: u32| norm(&self.edge_vector(h));
        let lengths: Vec<f64> = edges.iter().map(|&h| len(h)).collect();
        let mut d = Degenerate {
            median_area: median(areas.clone()),
            median_edge: median(lengths.clone()),
            ..Degenerate::default()
        };
        let (amin, lmin) = (
            DEGENERATE_AREA * d.median_area,
            DEGENERATE_EDGE * d.median_edge,
        );
        for (f, &a) in areas.iter().enumerate() {
            if a <= amin {
                d.faces += 1;
                d.first_face.get_or_insert(f as u32);
            }
        }
        for (&h, &l) in edges.iter().zip(&lengths) {
            if l <= lmin {
                d.edges += 1;
                d.first_edge.get_or_insert(h);
            }
        }
        d
    }
}

impl Mesh {
    /// The vertex copies of v's origin (v first), found through the crack mates around them.
    pub fn copies(&self, v: u32) -> Vec<u32> {
        let mut out = vec![v];
        let mut i = 0;
        while i < out.len() {
            let c = out[i];
            i += 1;
            let first = self.out[c as usize];
            if !self.is_boundary(first) {
                continue;
            }
            let last = self
                .outgoing(c)
                .last()
                .map(|h| super::prev(h))
                .unwrap_or(NONE);
            for (h, other_end) in [(first, true), (last, false)] {
                if h == NONE || !self.is_crack(h) {
                    continue;
                }
                let m = self.mate(h);
                let w = if other_end {
                    self.head(m)
                } else {
                    self.vert(m)
                };
                if !out.contains(&w) {
                    out.push(w);
                }
            }
        }
        out
    }

    /// Crack edges at v's origin (over all its copies): 1 at a tip, 2 inside a crack, 3 or
    /// more at a junction, 0 off the cracks.
    pub fn crack_degree(&self, v: u32) -> usize {
        let sides: usize = self
            .copies(v)
            .iter()
            .map(|&c| {
                let first = self.out[c as usize];
                if !self.is_boundary(first) {
                    return 0;
                }
                let last = self.outgoing(c).last().map(super::prev).unwrap();
                usize::from(self.is_crack(first)) + usize::from(self.is_crack(last))
            })
            .sum();
        sides / 2
    }
}

/// Outline turns sharper than this (degrees) are corners: a sliding corner node is held.
pub const CORNER_DEG: f64 = 30.0;

/// The directions an outline node may not move in when the outline slides (a roller, §4.1):
/// the in-plane normal of the outline at v (across it, in v's tangent plane), and at a corner
/// (the outline turning by more than `CORNER_DEG`) the other side's normal too, made
/// orthogonal to the first. Zero vectors where v's fan does not touch the outline (a crack
/// side does not count: a crack that reached the outline leaves each copy one outline edge).
pub fn outline_constraint(mesh: &Mesh, v: u32) -> [[f64; 3]; 2] {
    let none = [[0.0; 3]; 2];
    let first = mesh.out_halfedge(v);
    if !mesh.is_boundary(first) {
        return none;
    }
    let last = match mesh.outgoing(v).last() {
        Some(h) => super::prev(h),
        None => return none,
    };
    // Outline edges in their own faces (corner positions: a periodic mesh places a vertex
    // differently across a seam): first runs v → on, last runs back → v.
    let mut sides = Vec::with_capacity(2);
    if !mesh.is_crack(first) {
        sides.push(normalize(&mesh.edge_vector(first)));
    }
    if !mesh.is_crack(last) {
        sides.push(normalize(&mesh.edge_vector(last)));
    }
    if sides.is_empty() {
        return none; // both sides are crack edges
    }
    let n = vertex_normal(mesh, v);
    let across = |t: &[f64; 3]| normalize(&cross(t, &n));
    match sides.as_slice() {
        [t] => [across(t), [0.0; 3]],
        [a, b] if dot3(a, b) >= CORNER_DEG.to_radians().cos() => [
            across(&normalize(&[a[0] + b[0], a[1] + b[1], a[2] + b[2]])),
            [0.0; 3],
        ],
        [a, b] => {
            let m1 = across(a);
            let m2 = across(b);
            let d = dot3(&m1, &m2);
            let r = [m2[0] - d * m1[0], m2[1] - d * m1[1], m2[2] - d * m1[2]];
            if norm(&r) < 1e-9 {
                [m1, [0.0; 3]]
            } else {
                [m1, normalize(&r)]
            }
        }
        _ => none,
    }
}

fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Area-weighted normal of v's fan.
pub fn vertex_normal(mesh: &Mesh, v: u32) -> [f64; 3] {
    let mut n = [0.0; 3];
    for h in mesh.outgoing(v) {
        let p = mesh.face_pos(h / 3);
        let c = cross(&sub(&p[1], &p[0]), &sub(&p[2], &p[0]));
        for i in 0..3 {
            n[i] += c[i];
        }
    }
    normalize(&n)
}

/// Mean length of the mesh's edges (each counted once).
pub fn mean_edge_length(mesh: &Mesh) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for h in 0..mesh.n_halfedges() as u32 {
        let t = mesh.twin(h);
        if t == NONE || h < t {
            sum += norm(&mesh.edge_vector(h));
            n += 1;
        }
    }
    sum / n as f64
}
