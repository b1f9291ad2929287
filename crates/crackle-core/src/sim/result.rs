//! The result of a run as plain arrays, in input units: what the Python side writes to the
//! output folder (cracked mesh, crack network, per-face stress, displacement for widening,
//! §6.2), plus the counts and timings of the run.

use super::Simulation;
use crate::math::{cross, normalize, Sym3};
use crate::mesh::vertex_normal;
use std::collections::{BTreeMap, HashSet};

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
        let no = m.n_origins as usize;
        r.nodes = vec![[0.0; 3]; no];
        let mut nsum = vec![[0.0; 3]; no];
        for v in 0..nv {
            let o = m.origin[v] as usize;
            r.nodes[o] = r.vertices[v];
            let n = vertex_normal(m, v as u32);
            for i in 0..3 {
                nsum[o][i] += n[i];
            }
        }
        r.normals = nsum.iter().map(normalize).collect();
        let mut degree = vec![0u32; no];
        for h in 0..m.n_halfedges() as u32 {
            if !m.is_crack(h) {
                continue;
            }
            let t = m.tag(h);
            let mask = m.joint(h).with(t).mask;
            r.crack_sides
                .push([m.vert(h), m.head(h), t.set, t.iteration]);
            r.side_sets.push(mask);
            if h < m.mate(h) {
                let (a, b) = (m.origin[m.vert(h) as usize], m.origin[m.head(h) as usize]);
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
            r.edges.push([a, b, t.set, t.iteration]);
            r.edge_sets.push(j.mask);
            degree[a as usize] += 1;
            degree[b as usize] += 1;
        }
        r.outline = m.outline_loops();
        let on_outline: HashSet<u32> = r.outline.iter().flatten().copied().collect();
        r.tips = (0..no as u32)
            .filter(|&o| degree[o as usize] == 1 && !on_outline.contains(&o))
            .collect();
        let c = &mut r.counts;
        c.insert("triangles_in", self.triangles_in as u64);
        c.insert("triangles_out", nf as u64);
        c.insert("vertices_out", nv as u64);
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
