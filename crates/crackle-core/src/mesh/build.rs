//! Construction of a `Mesh` from a triangle soup, refusing what the method cannot run on.

use super::{next, CrackTag, JointMark, Mesh, MeshError, NONE};
use crate::math::{norm2, sub, tri_area};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A hasher for the integer keys of mesh construction (vertex ids, coordinate bits): each word
/// is mixed in by a multiply and the state finished by a 64-bit avalanche (MurmurHash3's
/// fmix64). The default SipHash guards against chosen keys, which a mesh's ids are not, at
/// several times the cost; the maps' contents do not depend on the hasher.
#[derive(Default)]
pub struct IdHasher(u64);

impl Hasher for IdHasher {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut w = [0u8; 8];
            w[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(w));
        }
    }
    fn write_u32(&mut self, x: u32) {
        self.write_u64(u64::from(x));
    }
    fn write_i64(&mut self, x: i64) {
        self.write_u64(x as u64);
    }
    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(23) ^ x).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
    fn finish(&self) -> u64 {
        let mut h = self.0;
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        h ^ (h >> 33)
    }
}

/// A hash map, and set, of integer keys by `IdHasher`.
pub type IdMap<K, V> = HashMap<K, V, BuildHasherDefault<IdHasher>>;
pub type IdHashSet<K> = std::collections::HashSet<K, BuildHasherDefault<IdHasher>>;

/// An empty `IdMap` with room for `capacity` entries.
pub fn id_map<K, V>(capacity: usize) -> IdMap<K, V> {
    HashMap::with_capacity_and_hasher(capacity, BuildHasherDefault::default())
}

/// What `from_triangles` changed in the input.
#[derive(Clone, Debug, Default)]
pub struct LoadReport {
    pub merged_vertices: usize,
    pub unreferenced_removed: usize,
    /// Input vertex id → mesh vertex id (`NONE` for unreferenced input vertices).
    pub input_to_mesh: Vec<u32>,
}

impl Mesh {
    /// Builds a mesh from a triangle soup: merges exactly duplicated vertices, drops
    /// unreferenced ones, and refuses what the method cannot run on (see `MeshError`).
    /// Vertex ids in errors are input ids.
    pub fn from_triangles(
        positions: &[[f64; 3]],
        faces: &[[i64; 3]],
    ) -> Result<(Mesh, LoadReport), MeshError> {
        Self::from_periodic_triangles(positions, faces, &[], [0.0, 0.0])
    }

    /// A periodic mesh from an *unwrapped* soup: faces are whole in the plane, and vertices
    /// that are images of one another (equal modulo the periods) are one vertex. Each vertex
    /// is wrapped into the base cell centred on the origin, `[−Px/2, Px/2) × [−Py/2, Py/2)`, and
    /// each face corner keeps its image's translation. The report maps input vertices to mesh
    /// vertices (images merged, like duplicates).
    pub fn from_unwrapped_triangles(
        positions: &[[f64; 3]],
        faces: &[[i64; 3]],
        period: [f64; 2],
    ) -> Result<(Mesh, LoadReport), MeshError> {
        check_soup(positions, faces)?;
        const STEPS: f64 = 1e9; // images closer than 1e-9 periods are one point
        let mut first: IdMap<(i64, i64, u64), usize> = id_map(positions.len());
        let mut wrapped = Vec::with_capacity(positions.len());
        for (i, p) in positions.iter().enumerate() {
            let k = [0, 1].map(|a| (p[a] / period[a] + 0.5).floor());
            let w = [p[0] - k[0] * period[0], p[1] - k[1] * period[1], p[2]];
            let q = |a: usize| ((w[a] / period[a] + 0.5) * STEPS).round().rem_euclid(STEPS) as i64;
            let z = if p[2] == 0.0 { 0 } else { p[2].to_bits() };
            let c = *first.entry((q(0), q(1), z)).or_insert(i);
            wrapped.push(if c == i { w } else { wrapped[c] });
        }
        // The corner's translation: its input point against the shared wrapped position.
        let offsets: Vec<[[i32; 2]; 3]> = faces
            .iter()
            .map(|f| {
                f.map(|i| {
                    let (p, w) = (positions[i as usize], wrapped[i as usize]);
                    [0, 1].map(|a| ((p[a] - w[a]) / period[a]).round() as i32)
                })
            })
            .collect();
        Self::from_periodic_triangles(&wrapped, faces, &offsets, period)
    }

    /// As `from_triangles`, for a periodic domain of periods `period` (x, y): each face corner
    /// lies at its vertex's position plus `offsets[face][corner]` periods, so a face across a
    /// seam stays whole. `offsets` empty means all zero. Twin corners must agree on the
    /// translation between their faces (`MeshError::PeriodMismatch`).
    pub fn from_periodic_triangles(
        positions: &[[f64; 3]],
        faces: &[[i64; 3]],
        offsets: &[[[i32; 2]; 3]],
        period: [f64; 2],
    ) -> Result<(Mesh, LoadReport), MeshError> {
        check_soup(positions, faces)?;
        let nv = positions.len();
        let mut report = LoadReport::default();
        let canon = merge_duplicates(positions, &mut report);
        let (new_id, pos, input_id) = compact(positions, faces, &canon, &mut report);
        let off: Vec<[i32; 2]> = if offsets.len() == faces.len() {
            offsets.iter().flatten().copied().collect()
        } else {
            vec![[0, 0]; faces.len() * 3]
        };
        let vert = corner_table(faces, &canon, &new_id, &pos, &off, period)?;
        report.input_to_mesh = (0..nv).map(|i| new_id[canon[i]]).collect();
        let twin = link_opposite_corners(&vert, &input_id)?;
        let n = pos.len();
        let nh = vert.len();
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
            off,
            period,
        };
        mesh.check_period_offsets(&input_id)?;
        mesh.choose_outgoing();
        mesh.check_manifold_vertices(&input_id)?;
        Ok((mesh, report))
    }

    /// Outgoing half-edges: prefer boundary ones.
    fn choose_outgoing(&mut self) {
        for h in 0..self.vert.len() as u32 {
            let v = self.vert[h as usize] as usize;
            if self.out[v] == NONE || self.twin[h as usize] == NONE {
                self.out[v] = h;
            }
        }
    }

    /// Twins place their edge with one translation between their faces.
    fn check_period_offsets(&self, input_id: &[usize]) -> Result<(), MeshError> {
        for h in 0..self.vert.len() as u32 {
            let t = self.twin[h as usize];
            if t != NONE && !self.twin_offsets_agree(h, t) {
                return Err(MeshError::PeriodMismatch {
                    a: input_id[self.vert(h) as usize],
                    b: input_id[self.head(h) as usize],
                });
            }
        }
        Ok(())
    }

    /// Manifold vertices: the walk from `out` must see every corner.
    fn check_manifold_vertices(&self, input_id: &[usize]) -> Result<(), MeshError> {
        let n = self.pos.len();
        let mut corners = vec![0u32; n];
        for &v in &self.vert {
            corners[v as usize] += 1;
        }
        for v in 0..n as u32 {
            let walked = self.outgoing(v).count() as u32;
            if walked != corners[v as usize] {
                return Err(MeshError::NonManifoldVertex {
                    vertex: input_id[v as usize],
                });
            }
        }
        Ok(())
    }
}

/// Refuses an empty soup, non-finite coordinates and face indices out of range.
fn check_soup(positions: &[[f64; 3]], faces: &[[i64; 3]]) -> Result<(), MeshError> {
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
    Ok(())
}

/// Per input vertex, the first input vertex with bitwise equal coordinates (-0.0 == 0.0).
fn merge_duplicates(positions: &[[f64; 3]], report: &mut LoadReport) -> Vec<usize> {
    let nv = positions.len();
    let key = |p: &[f64; 3]| p.map(|x| if x == 0.0 { 0u64 } else { x.to_bits() });
    let mut first: IdMap<[u64; 3], usize> = id_map(nv);
    let mut canon = vec![0usize; nv];
    for (i, p) in positions.iter().enumerate() {
        let c = *first.entry(key(p)).or_insert(i);
        canon[i] = c;
        if c != i {
            report.merged_vertices += 1;
        }
    }
    canon
}

/// Keeps the referenced canonical vertices in input order. Returns, per input vertex, its new
/// id (`NONE` if dropped), the kept positions, and per kept vertex its input id.
fn compact(
    positions: &[[f64; 3]],
    faces: &[[i64; 3]],
    canon: &[usize],
    report: &mut LoadReport,
) -> (Vec<u32>, Vec<[f64; 3]>, Vec<usize>) {
    let nv = positions.len();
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
    (new_id, pos, input_id)
}

/// The corner table (three vertices per face), refusing faces that repeat a vertex or have
/// (almost) zero area.
fn corner_table(
    faces: &[[i64; 3]],
    canon: &[usize],
    new_id: &[u32],
    pos: &[[f64; 3]],
    off: &[[i32; 2]],
    period: [f64; 2],
) -> Result<Vec<u32>, MeshError> {
    let mut vert = Vec::with_capacity(faces.len() * 3);
    for (fi, f) in faces.iter().enumerate() {
        let v = f.map(|i| new_id[canon[i as usize]]);
        if v[0] == v[1] || v[1] == v[2] || v[2] == v[0] {
            return Err(MeshError::DegenerateFace { face: fi });
        }
        let at = |k: usize| {
            let (p, o) = (pos[v[k] as usize], off[3 * fi + k]);
            [
                p[0] + o[0] as f64 * period[0],
                p[1] + o[1] as f64 * period[1],
                p[2],
            ]
        };
        let [p0, p1, p2] = [at(0), at(1), at(2)];
        let longest = norm2(&sub(&p1, &p0))
            .max(norm2(&sub(&p2, &p1)))
            .max(norm2(&sub(&p0, &p2)));
        if !(tri_area(&p0, &p1, &p2) > 1e-12 * longest) {
            return Err(MeshError::DegenerateFace { face: fi });
        }
        vert.extend_from_slice(&v);
    }
    Ok(vert)
}

/// Twins of the corner table's half-edges, refusing edges of more than two faces and edges
/// used twice in one direction (inconsistent orientation).
fn link_opposite_corners(vert: &[u32], input_id: &[usize]) -> Result<Vec<u32>, MeshError> {
    let nh = vert.len();
    let mut twin = vec![NONE; nh];
    // One map of directed edges: until the first error, an edge a–b has been seen at most once
    // each way (a second a → b is the error), so the faces on it so far are this one plus
    // one per direction already in the map.
    let key = |a: u32, b: u32| u64::from(a) << 32 | u64::from(b);
    let mut directed: IdMap<u64, u32> = id_map(nh);
    for h in 0..nh as u32 {
        let a = vert[h as usize];
        let b = vert[next(h) as usize];
        let (ia, ib) = (input_id[a as usize], input_id[b as usize]);
        let same = directed.contains_key(&key(a, b));
        if same && directed.contains_key(&key(b, a)) {
            return Err(MeshError::NonManifoldEdge {
                a: ia,
                b: ib,
                faces: 3,
            });
        }
        if same {
            return Err(MeshError::InconsistentOrientation { a: ia, b: ib });
        }
        directed.insert(key(a, b), h);
    }
    for h in 0..nh as u32 {
        let (a, b) = (vert[h as usize], vert[next(h) as usize]);
        if let Some(&g) = directed.get(&key(b, a)) {
            twin[h as usize] = g;
        }
    }
    Ok(twin)
}

#[cfg(test)]
mod tests {
    use super::{link_opposite_corners, next, MeshError, NONE};
    use rand::{Rng, SeedableRng};
    use std::collections::HashMap;

    /// The twin linking as it was with two SipHash maps (directed and undirected edges).
    fn reference(vert: &[u32], input_id: &[usize]) -> Result<Vec<u32>, MeshError> {
        let nh = vert.len();
        let mut twin = vec![NONE; nh];
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        let mut undirected: HashMap<(u32, u32), u32> = HashMap::new();
        for h in 0..nh as u32 {
            let (a, b) = (vert[h as usize], vert[next(h) as usize]);
            let (ia, ib) = (input_id[a as usize], input_id[b as usize]);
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
        Ok(twin)
    }

    /// Random corner tables over few vertices (shared edges, flipped faces, edges of three
    /// faces and more): the one-map linking gives the reference's twins or its first error.
    #[test]
    fn twins_and_errors_as_the_two_map_reference() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let (mut ok, mut err) = (0, 0);
        for _ in 0..3000 {
            let nv = rng.gen_range(3..9u32);
            let nf = rng.gen_range(1..8);
            let mut vert = Vec::new();
            for _ in 0..nf {
                let a = rng.gen_range(0..nv);
                let b = (a + rng.gen_range(1..nv)) % nv;
                let mut c = rng.gen_range(0..nv);
                while c == a || c == b {
                    c = rng.gen_range(0..nv);
                }
                vert.extend_from_slice(&[a, b, c]);
            }
            let input_id: Vec<usize> = (0..nv as usize).map(|i| 10 + i).collect();
            let got = link_opposite_corners(&vert, &input_id);
            assert_eq!(got, reference(&vert, &input_id), "{vert:?}");
            if got.is_ok() {
                ok += 1;
            } else {
                err += 1;
            }
        }
        assert!(ok > 300 && err > 300, "{ok} linked, {err} refused");
    }
}
