//! Edge paths that follow straight segments on a triangle mesh: how a crack network simulated
//! on a coarse proxy is carried onto a finer mesh (docs/scale.md). Pure geometry over index
//! arrays; the cut itself is the ordinary crack surgery (mark the path edges, split by fans).

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

/// Vertex adjacency in CSR form, with each edge's face count (1 = on the outline).
struct Graph {
    start: Vec<usize>,
    nbr: Vec<u32>,
    outline_edge: Vec<bool>,
    outline_vertex: Vec<bool>,
}

impl Graph {
    fn new(n: usize, tris: &[[u32; 3]]) -> Graph {
        // every directed edge once per face side, as one sortable key (a, b) -> a·n + b over
        // the unordered pair: a sort instead of a hash map (1M faces: 3M keys)
        let mut keys: Vec<u64> = tris
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
            .map(|(a, b)| a.min(b) as u64 * n as u64 + a.max(b) as u64)
            .collect();
        keys.sort_unstable();
        let mut edges: Vec<(u32, u32, bool)> = Vec::with_capacity(keys.len() / 2 + 1);
        let mut i = 0;
        while i < keys.len() {
            let mut j = i + 1;
            while j < keys.len() && keys[j] == keys[i] {
                j += 1;
            }
            let (a, b) = ((keys[i] / n as u64) as u32, (keys[i] % n as u64) as u32);
            edges.push((a, b, j - i == 1));
            i = j;
        }
        let mut start = vec![0usize; n + 1];
        for &(a, b, _) in &edges {
            start[a as usize + 1] += 1;
            start[b as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut nbr = vec![0u32; start[n]];
        let mut outline_edge = vec![false; start[n]];
        let mut outline_vertex = vec![false; n];
        for &(a, b, single) in &edges {
            for (u, w) in [(a, b), (b, a)] {
                let i = fill[u as usize];
                nbr[i] = w;
                outline_edge[i] = single;
                fill[u as usize] += 1;
            }
            if single {
                outline_vertex[a as usize] = true;
                outline_vertex[b as usize] = true;
            }
        }
        Graph {
            start,
            nbr,
            outline_edge,
            outline_vertex,
        }
    }
}

#[derive(PartialEq)]
struct Entry(f64, u32);
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        // min-heap on cost, ties by vertex id (deterministic)
        o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Distance from p to the segment a–b.
fn seg_dist(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if l2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]])
}

fn path_length(pos: &[[f64; 3]], path: &[u32]) -> f64 {
    path.windows(2)
        .map(|w| dist(pos[w[0] as usize], pos[w[1] as usize]))
        .sum()
}

/// For each segment `[a, b]` (vertex ids) with its guide polyline (from a's to b's position;
/// empty = the straight segment), the vertex path a → b along mesh edges that stays closest to
/// the guide: A* over edges with cost length · (1 + lateral / h), lateral being the edge
/// midpoint's distance from the guide and h the mesh's mean edge, so the path hugs the guide
/// without wandering. Paths are traced in order and a path never passes through a vertex an
/// earlier path used, except at its own ends: two carried cracks then meet only where their
/// segments share an end, and do not touch elsewhere (which would make a spurious crossing).
/// Outline edges are never used and outline vertices only as a path's end, so a carried crack
/// never runs along the boundary. Where the constraints leave no way, the path is traced
/// again without the used-vertex rule; a segment with a = b gives `[a]`, one whose end cannot be
/// reached at all an empty path.
pub fn trace_segments(
    pos: &[[f64; 3]],
    tris: &[[u32; 3]],
    segs: &[[u32; 2]],
    guides: &[Vec<[f64; 3]>],
) -> Vec<Vec<u32>> {
    let n = pos.len();
    let g = Graph::new(n, tris);
    let total: f64 = (0..n)
        .flat_map(|u| (g.start[u]..g.start[u + 1]).map(move |i| (u, i)))
        .map(|(u, i)| dist(pos[u], pos[g.nbr[i] as usize]))
        .sum();
    let h = if g.nbr.is_empty() {
        1.0
    } else {
        total / g.nbr.len() as f64
    };
    let mut used = vec![false; n];
    let mut search = Search::default();
    let mut out = Vec::with_capacity(segs.len());
    for (k, &[a, b]) in segs.iter().enumerate() {
        if a == b {
            out.push(vec![a]);
            continue;
        }
        let straight = [pos[a as usize], pos[b as usize]];
        let guide: &[[f64; 3]] = match guides.get(k) {
            Some(line) if line.len() >= 2 => line,
            _ => &straight,
        };
        // a way round the earlier paths that is much longer than the guide is worse than a
        // touch: then the path is traced again without the used-vertex rule
        let guide_len: f64 = guide.windows(2).map(|w| dist(w[0], w[1])).sum();
        let path = search
            .run(&g, pos, h, a, b, guide, Some(&used))
            .filter(|p| path_length(pos, p) <= 1.5 * guide_len + 2.0 * h)
            .or_else(|| search.run(&g, pos, h, a, b, guide, None))
            .unwrap_or_default();
        for &v in &path {
            used[v as usize] = true;
        }
        out.push(path);
    }
    out
}

/// The A* state, reused between segments.
#[derive(Default)]
struct Search {
    cost: HashMap<u32, f64>,
    prev: HashMap<u32, u32>,
    /// the guide piece nearest each reached vertex: a neighbour's nearest piece is looked for
    /// only a few pieces either side (the path advances along the guide), so a step costs O(1)
    /// whatever the guide's length
    piece: HashMap<u32, usize>,
    heap: BinaryHeap<Entry>,
}

/// Pieces either side of the current one that a step looks at.
const WINDOW: usize = 3;

/// (distance, piece) of p to the guide pieces [lo, hi].
fn near_piece(p: [f64; 3], guide: &[[f64; 3]], lo: usize, hi: usize) -> (f64, usize) {
    (lo..=hi)
        .map(|j| (seg_dist(p, guide[j], guide[j + 1]), j))
        .fold((f64::INFINITY, lo), |a, b| if b.0 < a.0 { b } else { a })
}

impl Search {
    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        g: &Graph,
        pos: &[[f64; 3]],
        h: f64,
        a: u32,
        b: u32,
        guide: &[[f64; 3]],
        used: Option<&[bool]>,
    ) -> Option<Vec<u32>> {
        let pb = pos[b as usize];
        self.cost.clear();
        self.prev.clear();
        self.piece.clear();
        self.heap.clear();
        self.cost.insert(a, 0.0);
        self.piece.insert(a, 0);
        let last = guide.len().saturating_sub(2);
        self.heap.push(Entry(dist(pos[a as usize], pb), a));
        let blocked = |w: u32| {
            w != b && (g.outline_vertex[w as usize] || used.is_some_and(|u| u[w as usize]))
        };
        while let Some(Entry(f, u)) = self.heap.pop() {
            if u == b {
                let mut path = vec![b];
                while *path.last().unwrap() != a {
                    path.push(self.prev[path.last().unwrap()]);
                }
                path.reverse();
                return Some(path);
            }
            let cu = self.cost[&u];
            if f > cu + dist(pos[u as usize], pb) + 1e-12 {
                continue; // stale entry
            }
            let ju = self.piece[&u];
            let (lo, hi) = (ju.saturating_sub(WINDOW), (ju + WINDOW).min(last));
            for i in g.start[u as usize]..g.start[u as usize + 1] {
                let w = g.nbr[i];
                if g.outline_edge[i] || blocked(w) {
                    continue;
                }
                let (pu, pw) = (pos[u as usize], pos[w as usize]);
                let mid = [
                    (pu[0] + pw[0]) / 2.0,
                    (pu[1] + pw[1]) / 2.0,
                    (pu[2] + pw[2]) / 2.0,
                ];
                let (dm, _) = near_piece(mid, guide, lo, hi);
                let (dw, jw) = near_piece(pw, guide, lo, hi);
                let lat = (dm + dw) / h;
                let c = cu + dist(pu, pw) * (1.0 + 4.0 * lat * lat);
                if self.cost.get(&w).map_or(true, |&old| c < old) {
                    self.cost.insert(w, c);
                    self.prev.insert(w, u);
                    self.piece.insert(w, jw);
                    self.heap.push(Entry(c + dist(pw, pb), w));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance from p to a polyline.
    fn polyline_dist(p: [f64; 3], line: &[[f64; 3]]) -> f64 {
        line.windows(2)
            .map(|w| seg_dist(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    }

    /// A regular grid of (n+1)² vertices on [0, n]², two triangles per cell.
    fn grid(n: u32) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                p.push([i as f64, j as f64, 0.0]);
            }
        }
        let id = |i: u32, j: u32| j * (n + 1) + i;
        let mut t = Vec::new();
        for j in 0..n {
            for i in 0..n {
                t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (p, t)
    }

    #[test]
    fn a_straight_segment_gives_the_straight_edge_path() {
        let (p, t) = grid(8);
        let id = |i: u32, j: u32| j * 9 + i;
        let paths = trace_segments(
            &p,
            &t,
            &[
                [id(1, 4), id(7, 4)],
                [id(2, 2), id(6, 6)],
                [id(3, 3), id(3, 3)],
            ],
            &[],
        );
        assert_eq!(paths[0], (1..=7).map(|i| id(i, 4)).collect::<Vec<_>>());
        // the diagonal of the grid's triangles is an edge path
        assert_eq!(paths[1], (2..=6).map(|i| id(i, i)).collect::<Vec<_>>());
        assert_eq!(paths[2], vec![id(3, 3)]);
    }

    #[test]
    fn paths_stay_near_the_segment_and_off_the_outline() {
        let (p, t) = grid(10);
        let id = |i: u32, j: u32| j * 11 + i;
        // from one outline vertex to another: must not run along the outline
        let path = &trace_segments(&p, &t, &[[id(0, 3), id(10, 6)]], &[])[0];
        assert_eq!((path[0], *path.last().unwrap()), (id(0, 3), id(10, 6)));
        for w in path.windows(2) {
            let (a, b) = (p[w[0] as usize], p[w[1] as usize]);
            assert!((a[0] - b[0]).abs() + (a[1] - b[1]).abs() > 0.0);
            // every vertex within 1.5 edges of the segment
            assert!(seg_dist(b, p[id(0, 3) as usize], p[id(10, 6) as usize]) < 1.5);
        }
        for &v in &path[1..path.len() - 1] {
            let q = p[v as usize];
            assert!(
                q[0] > 0.0 && q[0] < 10.0 && q[1] > 0.0 && q[1] < 10.0,
                "interior vertices only"
            );
        }
    }

    #[test]
    fn later_paths_do_not_touch_earlier_ones_and_follow_their_guide() {
        let (p, t) = grid(12);
        let id = |i: u32, j: u32| j * 13 + i;
        // a horizontal line, then one from its middle whose guide first runs close beside it
        let guide = vec![[6.0, 6.0, 0.0], [9.0, 6.4, 0.0], [11.0, 9.0, 0.0]];
        let segs = [[id(1, 6), id(11, 6)], [id(6, 6), id(11, 9)]];
        let paths = trace_segments(&p, &t, &segs, &[vec![], guide.clone()]);
        let first: std::collections::HashSet<u32> = paths[0].iter().copied().collect();
        assert_eq!(paths[1][0], id(6, 6));
        assert_eq!(*paths[1].last().unwrap(), id(11, 9));
        for &v in &paths[1][1..] {
            assert!(
                !first.contains(&v),
                "the second path touches the first at {v}"
            );
            assert!(polyline_dist(p[v as usize], &guide) < 1.5);
        }
        // without the first path, the second one would run along it (its guide is that close)
        let alone = trace_segments(&p, &t, &segs[1..], &[guide.clone()]);
        assert!(alone[0][1..].iter().any(|v| first.contains(v)));
    }
}
