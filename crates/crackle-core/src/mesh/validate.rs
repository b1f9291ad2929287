//! The mesh's invariant check, run after every mutation in tests.

use super::{face_of, Mesh, NONE};
use std::collections::HashMap;

impl Mesh {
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
        if self.off.len() != self.vert.len() {
            return Err("per-corner offsets out of step".into());
        }
        if !self.is_periodic() && self.off.iter().any(|&k| k != [0, 0]) {
            return Err("a corner offset on a mesh that is not periodic".into());
        }
        if self.origin.len() != nv || self.out.len() != nv {
            return Err("per-vertex arrays out of step".into());
        }
        let corners = self.check_halfedges()?;
        self.check_faces()?;
        self.check_vertices(&corners)?;
        self.check_origins()?;
        self.check_degenerate()
    }

    /// No degenerate face and no vanishing edge (`Mesh::degenerate`).
    fn check_degenerate(&self) -> Result<(), String> {
        let d = self.degenerate();
        if let Some(f) = d.first_face {
            return Err(format!(
                "{} degenerate faces (area ≤ {:e} × the median {:.3e}), the first face {f} with \
                 area {:.3e}",
                d.faces,
                super::DEGENERATE_AREA,
                d.median_area,
                self.face_area(f)
            ));
        }
        if let Some(h) = d.first_edge {
            return Err(format!(
                "{} vanishing edges (length ≤ {:e} × the median {:.3e}), the first from vertex {} \
                 to {}",
                d.edges,
                super::DEGENERATE_EDGE,
                d.median_edge,
                self.vert(h),
                self.head(h)
            ));
        }
        Ok(())
    }

    /// Twins, mates, tags, marks and joint marks of every half-edge; returns the number of
    /// corners of each vertex.
    fn check_halfedges(&self) -> Result<Vec<u32>, String> {
        let nh = self.vert.len() as u32;
        let nv = self.pos.len();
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
                if !self.twin_offsets_agree(h, t) {
                    return Err(format!("twins {h}/{t} disagree on their period offsets"));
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
                if !self.twin_offsets_agree(h, m) {
                    return Err(format!(
                        "crack sides {h}/{m} disagree on their period offsets"
                    ));
                }
            } else if self.tag(h).is_some() {
                return Err(format!("half-edge {h} is tagged but not mated"));
            } else if t == NONE && self.joint(h).is_some() {
                return Err(format!("outline half-edge {h} carries a joint mark"));
            }
        }
        Ok(corners)
    }

    /// Half-edge h and its opposite g (twin or mate, running the other way) place their edge
    /// with one translation T between the faces: corner g = corner next(h) + T and corner
    /// next(g) = corner h + T, i.e. off[g] − off[next h] = off[next g] − off[h].
    pub(crate) fn twin_offsets_agree(&self, h: u32, g: u32) -> bool {
        let (a, b) = (self.off[g as usize], self.off[super::next(h) as usize]);
        let (c, d) = (self.off[super::next(g) as usize], self.off[h as usize]);
        a[0] - b[0] == c[0] - d[0] && a[1] - b[1] == c[1] - d[1]
    }

    /// Every face has three distinct vertices and a positive area.
    fn check_faces(&self) -> Result<(), String> {
        for f in 0..self.n_faces() as u32 {
            let [a, b, c] = self.face(f);
            if a == b || b == c || c == a {
                return Err(format!("face {f} repeats a vertex"));
            }
            if !(self.face_area(f) > 0.0) {
                return Err(format!("face {f} has zero area"));
            }
        }
        Ok(())
    }

    /// Every vertex is referenced, manifold (one fan reached from `out`), starts its walk on
    /// the boundary where it has one, and has a finite position.
    fn check_vertices(&self, corners: &[u32]) -> Result<(), String> {
        let nv = self.pos.len();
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
        Ok(())
    }

    /// Copies of one origin share a position.
    fn check_origins(&self) -> Result<(), String> {
        let nv = self.pos.len();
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
