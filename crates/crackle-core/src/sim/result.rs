//! The result of a run as plain arrays, in input units: what the Python side writes to the
//! output folder (cracked mesh, crack network, per-face stress, displacement for widening,
//! §6.2), plus the counts and timings of the run.

use super::Simulation;
use crate::math::{cross, normalize, Sym3};
use crate::mesh::{next, vertex_normal};
use std::collections::{BTreeMap, HashMap, HashSet};

#[derive(Clone, Debug, Default)]
pub struct SimResult {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
    pub origin: Vec<u32>,
    pub face_stress: Vec<[f64; 6]>,
    /// One row per crack side: vertex1 vertex2 set iteration.
    pub crack_sides: Vec<[u32; 4]>,
    pub nodes: Vec<[f64; 3]>,
    pub normals: Vec<[f64; 3]>,
    /// Per crack side: the joint sets that cracked its edge, as a bitmask (bit s = set s; §7).
    pub side_sets: Vec<u32>,
    /// Crack network edges between nodes: i j set iteration (one per crack edge; set is the
    /// lowest set that cracked it). Between the sets of a multi-set run this includes the
    /// merged (closed) edges of earlier sets.
    pub edges: Vec<[u32; 4]>,
    /// Per network edge: the joint sets that cracked it, as a bitmask (§7).
    pub edge_sets: Vec<u32>,
    pub tips: Vec<u32>,
    /// Periodic domain: the periods (input units), and per network edge the translation in
    /// periods of its second node: edge (i, j) runs from `nodes[i]` to
    /// `nodes[j] + edge_offsets · period` (nodes lie in the base cell centred on the origin,
    /// `[−Px/2, Px/2) × [−Py/2, Py/2)`). Empty when not periodic.
    pub period: Option<[f64; 2]>,
    pub edge_offsets: Vec<[i32; 2]>,
    pub outline: Vec<Vec<u32>>,
    pub displacement: Vec<[f64; 3]>,
    pub area: f64,
    pub scale: f64,
    pub counts: BTreeMap<&'static str, u64>,
    pub seconds: BTreeMap<&'static str, f64>,
    pub stability_dt: f64,
    /// The Δt relaxation used (`relax_rate`, or just below the stability limit).
    pub relax_dt: f64,
}

impl Simulation {
    pub fn result(&self) -> SimResult {
        let m = &self.mesh;
        let inv = 1.0 / self.scale;
        let nv = m.n_vertices();
        let nf = m.n_faces();
        let mut r = SimResult {
            vertices: m.pos.iter().map(|p| p.map(|x| x * inv)).collect(),
            faces: (0..nf as u32).map(|f| m.face(f)).collect(),
            origin: m.origin.clone(),
            face_stress: (0..nf).map(|f| self.world_stress(f)).collect(),
            displacement: self.at.disp.iter().map(|d| d.map(|x| x * inv)).collect(),
            area: m.total_area() * inv * inv,
            scale: self.scale,
            stability_dt: self.stability_dt,
            relax_dt: self.relax_dt(),
            ..Default::default()
        };
        // A periodic mesh comes out unwrapped: one vertex per (vertex, translation) its
        // corners use, so every face is whole and every reader sees plain triangles.
        if m.is_periodic() {
            self.unwrap_images(&mut r);
        }
        let corner = |h: u32| -> u32 {
            if m.is_periodic() {
                r.faces[(h / 3) as usize][(h % 3) as usize]
            } else {
                m.vert(h)
            }
        };
        let no = m.n_origins as usize;
        r.nodes = vec![[0.0; 3]; no];
        let mut nsum = vec![[0.0; 3]; no];
        for v in 0..nv {
            let o = m.origin[v] as usize;
            r.nodes[o] = m.pos[v].map(|x| x * inv);
            let n = vertex_normal(m, v as u32);
            for i in 0..3 {
                nsum[o][i] += n[i];
            }
        }
        r.normals = nsum.iter().map(normalize).collect();
        let period = m.period().map(|x| x * inv);
        if m.is_periodic() {
            r.period = Some(period);
            for p in r.nodes.iter_mut() {
                for i in 0..2 {
                    p[i] -= period[i] * (p[i] / period[i] + 0.5).floor();
                }
            }
        }
        // Translation of edge h's head node: nodes[b] + k P = nodes[a] + (h's edge vector).
        let edge_offset = |h: u32, a: u32, b: u32| -> [i32; 2] {
            let e = m.edge_vector(h).map(|x| x * inv);
            let (na, nb) = (r.nodes[a as usize], r.nodes[b as usize]);
            [0, 1].map(|i| ((na[i] + e[i] - nb[i]) / period[i]).round() as i32)
        };
        let mut offsets = Vec::new();
        let mut degree = vec![0u32; no];
        for h in 0..m.n_halfedges() as u32 {
            if !m.is_crack(h) {
                continue;
            }
            let t = m.tag(h);
            let mask = m.joint(h).with(t).mask;
            r.crack_sides
                .push([corner(h), corner(next(h)), t.set, t.iteration]);
            r.side_sets.push(mask);
            if h < m.mate(h) {
                let (a, b) = (m.origin[m.vert(h) as usize], m.origin[m.head(h) as usize]);
                if m.is_periodic() {
                    offsets.push(edge_offset(h, a, b));
                }
                r.edges.push([a, b, t.set, t.iteration]);
                r.edge_sets.push(mask);
                degree[a as usize] += 1;
                degree[b as usize] += 1;
            }
        }
        // Merged edges of earlier joint sets (closed while a later set runs).
        for h in m.joint_edges() {
            let (j, t) = (m.joint(h), m.joint(h).tag());
            let (a, b) = (m.origin[m.vert(h) as usize], m.origin[m.head(h) as usize]);
            if m.is_periodic() {
                offsets.push(edge_offset(h, a, b));
            }
            r.edges.push([a, b, t.set, t.iteration]);
            r.edge_sets.push(j.mask);
            degree[a as usize] += 1;
            degree[b as usize] += 1;
        }
        r.edge_offsets = offsets;
        r.outline = m.outline_loops();
        let on_outline: HashSet<u32> = r.outline.iter().flatten().copied().collect();
        r.tips = (0..no as u32)
            .filter(|&o| degree[o as usize] == 1 && !on_outline.contains(&o))
            .collect();
        let c = &mut r.counts;
        c.insert("triangles_in", self.triangles_in as u64);
        c.insert("triangles_out", nf as u64);
        c.insert("vertices_out", r.vertices.len() as u64);
        c.insert("crack_edges", r.edges.len() as u64);
        c.insert("crack_events", self.crack_events);
        c.insert("noops", self.noops);
        c.insert("iterations", (self.iteration - self.finish_rounds) as u64);
        c.insert("finish_rounds", self.finish_rounds as u64);
        c.insert("joint_sets", self.set as u64 + 1);
        c.insert("tips", r.tips.len() as u64);
        c.insert("relax_tri_steps", self.timings.relax_tri_steps);
        let t = &self.timings;
        let s = &mut r.seconds;
        s.insert("setup", t.setup);
        s.insert("relax", t.relax);
        s.insert("separation", t.separation);
        s.insert("crack", t.crack);
        s.insert("total", t.setup + t.relax + t.separation + t.crack);
        r
    }

    /// Replaces `r`'s vertices, faces, origins and displacements by the unwrapped images of a
    /// periodic mesh (one per vertex and translation its corners use); returns per image its
    /// mesh vertex.
    fn unwrap_images(&self, r: &mut SimResult) -> Vec<u32> {
        let m = &self.mesh;
        let inv = 1.0 / self.scale;
        let mut id: HashMap<(u32, [i32; 2]), u32> = HashMap::with_capacity(m.n_vertices() * 5 / 4);
        let mut src = Vec::with_capacity(m.n_vertices() * 5 / 4);
        let mut vertices = Vec::with_capacity(src.capacity());
        let mut faces = Vec::with_capacity(m.n_faces());
        for f in 0..m.n_faces() as u32 {
            let mut face = [0u32; 3];
            for k in 0..3 {
                let h = 3 * f + k;
                let key = (m.vert(h), m.corner_offset(h));
                face[k as usize] = *id.entry(key).or_insert_with(|| {
                    src.push(key.0);
                    vertices.push(m.corner_pos(h).map(|x| x * inv));
                    (src.len() - 1) as u32
                });
            }
            faces.push(face);
        }
        r.vertices = vertices;
        r.faces = faces;
        r.origin = src.iter().map(|&v| m.origin[v as usize]).collect();
        r.displacement = src
            .iter()
            .map(|&v| self.at.disp[v as usize].map(|x| x * inv))
            .collect();
        src
    }

    /// Current face centroids and unit normals, in input units.
    pub fn face_frames(&self) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        let inv = 1.0 / self.scale;
        (0..self.mesh.n_faces() as u32)
            .map(|f| {
                let p = self.mesh.face_pos(f);
                let c = [0, 1, 2].map(|i| (p[0][i] + p[1][i] + p[2][i]) / 3.0 * inv);
                let e = &self.at.el[f as usize];
                (c, cross(&e.u, &e.v))
            })
            .unzip()
    }

    /// World-space stress E σ Eᵀ of face f.
    pub fn world_stress(&self, f: usize) -> Sym3 {
        let e = &self.at.el[f];
        let s = self.at.sigma[f];
        let (u, v) = (e.u, e.v);
        let m = |i: usize, j: usize| {
            s[0] * u[i] * u[j] + s[1] * (u[i] * v[j] + v[i] * u[j]) + s[2] * v[i] * v[j]
        };
        [m(0, 0), m(0, 1), m(0, 2), m(1, 1), m(1, 2), m(2, 2)]
    }
}
