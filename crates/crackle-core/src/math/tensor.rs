//! Small symmetric tensors: 2×2 stress in a triangle's frame, 3×3 separation tensors.

use super::vec::norm;

/// Symmetric 2×2 `[xx, xy, yy]` in a triangle's basis E (stress σ, tension positive).
pub type Sym2 = [f64; 3];
/// Symmetric 3×3 `[xx, xy, xz, yy, yz, zz]` in world coordinates.
pub type Sym3 = [f64; 6];

/// Eigen-decomposition of a symmetric 2×2: (λ₁ ≥ λ₂, unit eigenvector of λ₁).
pub fn eig2(s: &Sym2) -> (f64, f64, [f64; 2]) {
    let [a, b, c] = *s;
    let mean = 0.5 * (a + c);
    let half = 0.5 * (a - c);
    let r = (half * half + b * b).sqrt();
    let l1 = mean + r;
    let l2 = mean - r;
    // Eigenvector of l1: angle θ with tan 2θ = 2b/(a−c).
    let th = 0.5 * b.atan2(half);
    (l1, l2, [th.cos(), th.sin()])
}

/// Outer product x xᵀ / |x| (the m() of eq. 3.3); zero for x = 0.
#[inline]
pub fn m_outer(x: &[f64; 3]) -> Sym3 {
    let n = norm(x);
    if n == 0.0 {
        return [0.0; 6];
    }
    let k = 1.0 / n;
    [
        x[0] * x[0] * k,
        x[0] * x[1] * k,
        x[0] * x[2] * k,
        x[1] * x[1] * k,
        x[1] * x[2] * k,
        x[2] * x[2] * k,
    ]
}

#[inline]
pub fn add3(a: &mut Sym3, b: &Sym3, s: f64) {
    for i in 0..6 {
        a[i] += s * b[i];
    }
}

/// Outer product n nᵀ of a 3-vector.
pub fn outer(n: &[f64; 3]) -> Sym3 {
    [
        n[0] * n[0],
        n[0] * n[1],
        n[0] * n[2],
        n[1] * n[1],
        n[1] * n[2],
        n[2] * n[2],
    ]
}

/// Largest eigenvalue of a symmetric 3×3, closed form (trigonometric method).
pub fn max_eigenvalue(a: &Sym3) -> f64 {
    let [xx, xy, xz, yy, yz, zz] = *a;
    let p1 = xy * xy + xz * xz + yz * yz;
    let q = (xx + yy + zz) / 3.0;
    let p2 = (xx - q).powi(2) + (yy - q).powi(2) + (zz - q).powi(2) + 2.0 * p1;
    if p2 <= 1e-300 {
        return q;
    }
    let p = (p2 / 6.0).sqrt();
    let inv = 1.0 / p;
    let (b00, b11, b22) = ((xx - q) * inv, (yy - q) * inv, (zz - q) * inv);
    let (b01, b02, b12) = (xy * inv, xz * inv, yz * inv);
    let det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02);
    let r = (0.5 * det).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * phi.cos()
}

/// Gershgorin bound: no eigenvalue exceeds max_i (a_ii + Σ_{j≠i} |a_ij|). Lets the refresh
/// skip the exact eigenvalue of nodes that cannot fail.
#[inline]
pub fn eigenvalue_bound(a: &Sym3) -> f64 {
    let [xx, xy, xz, yy, yz, zz] = *a;
    (xx + xy.abs() + xz.abs())
        .max(yy + xy.abs() + yz.abs())
        .max(zz + xz.abs() + yz.abs())
}

/// Largest eigenvalue and its unit eigenvector (used once per crack event).
pub fn max_eigenpair(a: &Sym3) -> (f64, [f64; 3]) {
    let [xx, xy, xz, yy, yz, zz] = *a;
    let m = nalgebra::Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    let e = nalgebra::SymmetricEigen::new(m);
    let mut best = 0;
    for i in 1..3 {
        if e.eigenvalues[i] > e.eigenvalues[best] {
            best = i;
        }
    }
    let v = e.eigenvectors.column(best);
    (e.eigenvalues[best], [v[0], v[1], v[2]])
}

/// Bilinear form aᵀ T b.
pub fn bilinear(t: &Sym3, a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let [xx, xy, xz, yy, yz, zz] = *t;
    a[0] * (xx * b[0] + xy * b[1] + xz * b[2])
        + a[1] * (xy * b[0] + yy * b[1] + yz * b[2])
        + a[2] * (xz * b[0] + yz * b[1] + zz * b[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eig2_of_known_matrix() {
        // [[2,1],[1,2]]: eigenvalues 3, 1; eigenvector (1,1)/√2.
        let (l1, l2, n) = eig2(&[2.0, 1.0, 2.0]);
        assert!((l1 - 3.0).abs() < 1e-12 && (l2 - 1.0).abs() < 1e-12);
        assert!((n[0].abs() - 0.5f64.sqrt()).abs() < 1e-12 && (n[0] - n[1]).abs() < 1e-12);
        // Diagonal with yy larger: eigenvector along y.
        let (l1, _, n) = eig2(&[1.0, 0.0, 4.0]);
        assert!((l1 - 4.0).abs() < 1e-12 && n[1].abs() > 0.999999);
    }

    #[test]
    fn max_eigenvalue_matches_nalgebra() {
        let cases: [Sym3; 4] = [
            [1.0, 0.0, 0.0, 2.0, 0.0, 3.0],
            [2.0, 0.5, -0.3, 1.0, 0.2, -1.0],
            [1.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [0.3, 0.1, 0.0, 0.3, 0.0, 0.0],
        ];
        for c in cases {
            let (l, v) = max_eigenpair(&c);
            // acos near ±1 costs ~√ε: fine for queue priorities (the crack uses the pair).
            assert!(
                (max_eigenvalue(&c) - l).abs() < 1e-7,
                "{c:?} {} {l}",
                max_eigenvalue(&c)
            );
            assert!((bilinear(&c, &v, &v) - l).abs() < 1e-9);
        }
    }
}
