//! Procedural meshes, a tiny OBJ reader and mud-like parameters for tests and benchmarks
//! (not the product's built-in meshes, which are made in Python with isotropic remeshing).

use crate::Params;
use rand::{Rng, SeedableRng};

/// Mud-like parameters (shrinkage 0.5, τ 0.12, three relaxation steps, a sliding outline)
/// with `iterations` and η = `eta`: a pattern that cracks on every iteration.
pub fn mud_params(iterations: u32, eta: u32) -> Params {
    let mut p = Params::default();
    p.toughness = 0.12;
    p.iterations = iterations;
    p.cracks_per_iteration = eta;
    p.relax_steps = 3;
    p.relax_rate = 0.075;
    p.initial_shrinkage = 0.5;
    p.propagation = 0.85;
    p.stress_noise = 0.03;
    p.slide_outline = 1;
    p
}

pub type Soup = (Vec<[f64; 3]>, Vec<[i64; 3]>);

/// An n×n-quad square in z = 0 of side 2, each quad split along a random diagonal, interior
/// points jittered by `jitter` × spacing (good enough for surgery tests; not for patterns).
pub fn grid_plane(n: usize, jitter: f64, seed: u64) -> Soup {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let h = 2.0 / n as f64;
    let mut v = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (mut x, mut y) = (-1.0 + i as f64 * h, -1.0 + j as f64 * h);
            if i > 0 && i < n && j > 0 && j < n {
                x += jitter * h * (rng.gen::<f64>() - 0.5);
                y += jitter * h * (rng.gen::<f64>() - 0.5);
            }
            v.push([x, y, 0.0]);
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as i64;
    let mut f = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if rng.gen::<bool>() {
                f.push([a, b, c]);
                f.push([a, c, d]);
            } else {
                f.push([a, b, d]);
                f.push([b, c, d]);
            }
        }
    }
    (v, f)
}

/// A periodic soup: positions, faces, per face corner its translation in periods, periods.
pub type PeriodicSoup = (Vec<[f64; 3]>, Vec<[i64; 3]>, Vec<[[i32; 2]; 3]>, [f64; 2]);

/// A flat torus: the square [−1, 1)² of period 2 in x and y as n×n quads, each split along a
/// random diagonal, every point jittered by `jitter` × spacing; quads across the seams take
/// the first row's and column's vertices with a translation of one period.
pub fn periodic_grid(n: usize, jitter: f64, seed: u64) -> PeriodicSoup {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let h = 2.0 / n as f64;
    let mut v = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let x = -1.0 + i as f64 * h + jitter * h * (rng.gen::<f64>() - 0.5);
            let y = -1.0 + j as f64 * h + jitter * h * (rng.gen::<f64>() - 0.5);
            v.push([x, y, 0.0]);
        }
    }
    let corner =
        |i: usize, j: usize| ((j % n * n + i % n) as i64, [(i / n) as i32, (j / n) as i32]);
    let (mut f, mut off) = (Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (
                corner(i, j),
                corner(i + 1, j),
                corner(i + 1, j + 1),
                corner(i, j + 1),
            );
            let tris = if rng.gen::<bool>() {
                [[a, b, c], [a, c, d]]
            } else {
                [[a, b, d], [b, c, d]]
            };
            for t in tris {
                f.push(t.map(|x| x.0));
                off.push(t.map(|x| x.1));
            }
        }
    }
    (v, f, off, [2.0, 2.0])
}

/// The soup unwrapped (one vertex per corner, at its translated place), as Python gives it.
pub fn unwrapped(soup: &PeriodicSoup) -> (Vec<[f64; 3]>, Vec<[i64; 3]>) {
    let (v, f, off, p) = soup;
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    for (t, o) in f.iter().zip(off) {
        let mut face = [0i64; 3];
        for k in 0..3 {
            let q = v[t[k] as usize];
            pos.push([
                q[0] + o[k][0] as f64 * p[0],
                q[1] + o[k][1] as f64 * p[1],
                q[2],
            ]);
            face[k] = (pos.len() - 1) as i64;
        }
        faces.push(face);
    }
    (pos, faces)
}

/// Icosahedron subdivided `levels` times, projected to the unit sphere.
pub fn icosphere(levels: usize) -> Soup {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut f: Vec<[i64; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut nf = Vec::new();
        let mut midpoint = |a: i64, b: i64, v: &mut Vec<[f64; 3]>| -> i64 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (v[a as usize], v[b as usize]);
                v.push([
                    (p[0] + q[0]) / 2.0,
                    (p[1] + q[1]) / 2.0,
                    (p[2] + q[2]) / 2.0,
                ]);
                (v.len() - 1) as i64
            })
        };
        for [a, b, c] in f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    for p in v.iter_mut() {
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        *p = p.map(|x| x / n);
    }
    (v, f)
}

/// Torus about z (radii R, r), nu × nv quads split alternately.
pub fn torus(nu: usize, nv: usize, big: f64, small: f64) -> Soup {
    let mut v = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let (u, w) = (
                std::f64::consts::TAU * (i as f64 + 0.5 * (j % 2) as f64) / nu as f64,
                std::f64::consts::TAU * j as f64 / nv as f64,
            );
            let rr = big + small * w.cos();
            v.push([rr * u.cos(), rr * u.sin(), small * w.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((j % nv) * nu + (i % nu)) as i64;
    let mut f = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            f.push([a, b, c]);
            f.push([a, c, d]);
        }
    }
    (v, f)
}

/// A regular fan: a centre vertex and k vertices on the unit circle.
pub fn regular_fan(k: usize) -> Soup {
    let mut v = vec![[0.0, 0.0, 0.0]];
    for i in 0..k {
        let a = std::f64::consts::TAU * i as f64 / k as f64;
        v.push([a.cos(), a.sin(), 0.0]);
    }
    let f = (0..k)
        .map(|i| [0, 1 + i as i64, 1 + ((i + 1) % k) as i64])
        .collect();
    (v, f)
}

/// Reads the vertices and (triangulated) faces of an OBJ file.
pub fn read_obj(path: &std::path::Path) -> std::io::Result<Soup> {
    let text = std::fs::read_to_string(path)?;
    let (mut v, mut f) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).map(|x| x.parse().unwrap_or(f64::NAN)).collect();
                v.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let idx: Vec<i64> = it
                    .map(|t| t.split('/').next().unwrap().parse::<i64>().unwrap() - 1)
                    .collect();
                for k in 1..idx.len() - 1 {
                    f.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok((v, f))
}
