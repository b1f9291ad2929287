//! Distance from points to the nearest of a set of segments (the crack distance of the
//! outputs, §6.1): exact, by a uniform grid of the segments searched in growing shells.

use crate::math::{dot, sub};
use rayon::prelude::*;

/// Distance from each point to the nearest segment `a[i]`–`b[i]`, at most `cap` (`cap` where
/// there is no segment). Exact: every segment that can be nearer than the best found is
/// visited. Each point is independent, so the result does not depend on the thread count.
pub fn segment_distances(
    points: &[[f64; 3]],
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    cap: f64,
) -> Vec<f64> {
    assert_eq!(a.len(), b.len());
    if a.is_empty() {
        return vec![cap; points.len()];
    }
    let grid = Grid::new(a, b);
    points
        .par_chunks(1024)
        .flat_map_iter(|chunk| {
            chunk
                .iter()
                .map(|p| grid.nearest(p, a, b, cap))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Distance from `p` to the segment `a`–`b` (the closest point clamped to the segment).
#[inline]
pub fn point_segment_distance(p: &[f64; 3], a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let ab = sub(b, a);
    let ap = sub(p, a);
    let t = (dot(&ap, &ab) / dot(&ab, &ab).max(1e-300)).clamp(0.0, 1.0);
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]];
    dot(&d, &d).sqrt()
}

/// Segments binned into the cells their bounding boxes overlap (CSR: cell → segment ids).
struct Grid {
    lo: [f64; 3],
    cell: f64,
    dims: [i64; 3],
    start: Vec<u32>,
    ids: Vec<u32>,
}

impl Grid {
    fn new(a: &[[f64; 3]], b: &[[f64; 3]]) -> Grid {
        let n = a.len();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        let mut len = 0.0;
        for (p, q) in a.iter().zip(b) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]).min(q[k]);
                hi[k] = hi[k].max(p[k]).max(q[k]);
            }
            let d = sub(q, p);
            len += dot(&d, &d).sqrt();
        }
        let extent = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        let diag = dot(&extent, &extent).sqrt();
        // cells of about two mean segment lengths, but no more than ~8 per segment
        let mut cell = (2.0 * len / n as f64).max(1e-9 * diag).max(1e-300);
        let dims_of = |c: f64| extent.map(|e| ((e / c).floor() as i64 + 1).max(1));
        let mut dims = dims_of(cell);
        while (dims[0] as f64) * (dims[1] as f64) * (dims[2] as f64) > 8.0 * n as f64 + 64.0 {
            cell *= 1.25;
            dims = dims_of(cell);
        }
        let ncell = (dims[0] * dims[1] * dims[2]) as usize;
        let cell_range = |i: usize| {
            let (p, q) = (&a[i], &b[i]);
            let mut r = [[0i64; 2]; 3];
            for k in 0..3 {
                let c0 = ((p[k].min(q[k]) - lo[k]) / cell).floor() as i64;
                let c1 = ((p[k].max(q[k]) - lo[k]) / cell).floor() as i64;
                r[k] = [c0.clamp(0, dims[k] - 1), c1.clamp(0, dims[k] - 1)];
            }
            r
        };
        let index = |x: i64, y: i64, z: i64| ((z * dims[1] + y) * dims[0] + x) as usize;
        let mut count = vec![0u32; ncell + 1];
        for i in 0..n {
            let r = cell_range(i);
            for z in r[2][0]..=r[2][1] {
                for y in r[1][0]..=r[1][1] {
                    for x in r[0][0]..=r[0][1] {
                        count[index(x, y, z) + 1] += 1;
                    }
                }
            }
        }
        for c in 0..ncell {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut ids = vec![0u32; count[ncell] as usize];
        for i in 0..n {
            let r = cell_range(i);
            for z in r[2][0]..=r[2][1] {
                for y in r[1][0]..=r[1][1] {
                    for x in r[0][0]..=r[0][1] {
                        let c = index(x, y, z);
                        ids[fill[c] as usize] = i as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        Grid {
            lo,
            cell,
            dims,
            start: count,
            ids,
        }
    }

    fn nearest(&self, p: &[f64; 3], a: &[[f64; 3]], b: &[[f64; 3]], cap: f64) -> f64 {
        let d = self.dims;
        let mut c = [0i64; 3];
        for k in 0..3 {
            let x = ((p[k] - self.lo[k]) / self.cell).floor();
            // far outside: clamp the index (the shell bound below stays valid)
            c[k] = x.clamp(-(1i64 << 40) as f64, (1i64 << 40) as f64) as i64;
        }
        // shells closer than the grid's box hold no cell
        let mut r0 = 0i64;
        for k in 0..3 {
            r0 = r0.max(-c[k]).max(c[k] - (d[k] - 1));
        }
        let r_max = (0..3).map(|k| c[k].max(d[k] - 1 - c[k])).max().unwrap_or(0);
        let mut best = cap;
        let mut r = r0;
        while r <= r_max {
            // every cell of shell r lies at least (r - 1) cells from p
            if (r - 1) as f64 * self.cell >= best {
                break;
            }
            let (z0, z1) = ((c[2] - r).max(0), (c[2] + r).min(d[2] - 1));
            let (y0, y1) = ((c[1] - r).max(0), (c[1] + r).min(d[1] - 1));
            let (x0, x1) = ((c[0] - r).max(0), (c[0] + r).min(d[0] - 1));
            for z in z0..=z1 {
                let zs = (z - c[2]).abs() == r;
                for y in y0..=y1 {
                    let ys = zs || (y - c[1]).abs() == r;
                    let row = (z * d[1] + y) * d[0];
                    let mut visit = |x: i64| {
                        let cell = (row + x) as usize;
                        for &i in
                            &self.ids[self.start[cell] as usize..self.start[cell + 1] as usize]
                        {
                            let i = i as usize;
                            let dist = point_segment_distance(p, &a[i], &b[i]);
                            if dist < best {
                                best = dist;
                            }
                        }
                    };
                    if ys {
                        for x in x0..=x1 {
                            visit(x);
                        }
                    } else {
                        for x in [c[0] - r, c[0] + r] {
                            if x >= x0 && x <= x1 {
                                visit(x);
                            }
                        }
                    }
                }
            }
            r += 1;
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn matches_brute_force() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        for (n, flat) in [(1usize, false), (7, true), (300, true), (300, false)] {
            let pt = |rng: &mut rand_pcg::Pcg64| {
                let z = if flat { 0.5 } else { rng.gen::<f64>() };
                [rng.gen::<f64>(), rng.gen::<f64>(), z]
            };
            let a: Vec<[f64; 3]> = (0..n).map(|_| pt(&mut rng)).collect();
            let b: Vec<[f64; 3]> = a
                .iter()
                .map(|p| {
                    [
                        p[0] + 0.03 * rng.gen::<f64>(),
                        p[1] + 0.03 * rng.gen::<f64>(),
                        p[2],
                    ]
                })
                .collect();
            let mut pts: Vec<[f64; 3]> = (0..500).map(|_| pt(&mut rng)).collect();
            pts.push([5.0, -3.0, 2.0]); // far outside
            let got = segment_distances(&pts, &a, &b, 100.0);
            for (p, g) in pts.iter().zip(&got) {
                let want = (0..n)
                    .map(|i| point_segment_distance(p, &a[i], &b[i]))
                    .fold(100.0f64, f64::min);
                assert_eq!(*g, want);
            }
            let capped = segment_distances(&pts, &a, &b, 0.01);
            assert!(capped.iter().all(|&d| d <= 0.01));
        }
        assert_eq!(segment_distances(&[[0.0; 3]], &[], &[], 2.0), vec![2.0]);
    }
}
