//! Per-triangle frame, area and barycentric basis β (thesis §3.3, eq. 3.2; §5.2, eqs. 5.4–5.5).

use crate::math::{cross, dot, normalize, sub, tri_area};
use nalgebra::Matrix3;

/// Cached per-triangle data, rebuilt whenever the triangle's corners change.
#[derive(Clone, Copy, Debug, Default)]
pub struct Element {
    /// Orthonormal in-plane basis E = [û v̂] (Fig. 3.5); û × v̂ is the face normal.
    pub u: [f64; 3],
    pub v: [f64; 3],
    pub area: f64,
    /// b_j = (β_j1, β_j2): gradient of corner j's barycentric coordinate in E, after the
    /// singular-value clamp; Σ_j b_j = 0, so the corner forces of a triangle sum to zero.
    pub b: [[f64; 2]; 3],
}

/// The basis of Fig. 3.5: û = (p₂ − p₁)/|·|, n = û × (p₃ − p₁), v̂ = n̂ × û.
pub fn initial_basis(p: &[[f64; 3]; 3]) -> ([f64; 3], [f64; 3]) {
    let u = normalize(&sub(&p[1], &p[0]));
    let n = normalize(&cross(&u, &sub(&p[2], &p[0])));
    let v = cross(&n, &u);
    (u, v)
}

/// β = [m₁ m₂ m₃; 1 1 1]⁻¹ with m_j = Eᵀ(p_j − p₁) (eq. 3.2).
pub fn beta(p: &[[f64; 3]; 3], u: &[f64; 3], v: &[f64; 3]) -> Matrix3<f64> {
    let m: Vec<[f64; 2]> = p
        .iter()
        .map(|pj| {
            let d = sub(pj, &p[0]);
            [dot(&d, u), dot(&d, v)]
        })
        .collect();
    let mm = Matrix3::new(
        m[0][0], m[1][0], m[2][0], m[0][1], m[1][1], m[2][1], 1.0, 1.0, 1.0,
    );
    mm.try_inverse().unwrap_or_else(Matrix3::zeros)
}

/// Largest singular value of β (the summand of eq. 5.4): √λ_max(βᵀβ), closed form.
pub fn beta_max_singular(p: &[[f64; 3]; 3], u: &[f64; 3], v: &[f64; 3]) -> f64 {
    max_singular(&beta(p, u, v))
}

fn max_singular(b: &Matrix3<f64>) -> f64 {
    let g = b.transpose() * b;
    let s = [
        g[(0, 0)],
        g[(0, 1)],
        g[(0, 2)],
        g[(1, 1)],
        g[(1, 2)],
        g[(2, 2)],
    ];
    crate::math::max_eigenvalue(&s).max(0.0).sqrt()
}

/// β with its singular values clamped to ζ (eq. 5.5); unchanged if none exceeds ζ.
pub fn clamp_beta(b: Matrix3<f64>, zeta: f64) -> Matrix3<f64> {
    // ‖β‖_F bounds the largest singular value: well-shaped triangles skip the SVD.
    if b.norm() <= zeta {
        return b;
    }
    let svd = b.svd(true, true);
    if svd.singular_values.max() <= zeta {
        return b;
    }
    let mut svd = svd;
    for s in svd.singular_values.iter_mut() {
        *s = s.min(zeta);
    }
    svd.recompose().unwrap_or(b)
}

/// Builds the element for corners p in the given basis (inherited from a parent triangle or
/// from `initial_basis`). The clamped gradients are re-centred (b_j −= mean) so that a
/// triangle's forces still sum to zero: the clamp of eq. 5.5 alone does not preserve
/// Σ_j β_jl = 0, and a non-zero sum would be a spurious net force on every sliver.
pub fn build(p: &[[f64; 3]; 3], u: [f64; 3], v: [f64; 3], zeta: f64) -> Element {
    let bt = clamp_beta(beta(p, &u, &v), zeta);
    let mut b = [[0.0; 2]; 3];
    for j in 0..3 {
        b[j] = [bt[(j, 0)], bt[(j, 1)]];
    }
    for l in 0..2 {
        let mean = (b[0][l] + b[1][l] + b[2][l]) / 3.0;
        for bj in b.iter_mut() {
            bj[l] -= mean;
        }
    }
    Element {
        u,
        v,
        area: tri_area(&p[0], &p[1], &p[2]),
        b,
    }
}

/// ζ = m · mean over triangles of β's largest singular value (eq. 5.4).
pub fn clamp_threshold(max_singulars: &[f64], m: f64) -> f64 {
    if max_singulars.is_empty() {
        return f64::INFINITY;
    }
    m * max_singulars.iter().sum::<f64>() / max_singulars.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_gives_barycentric_gradients() {
        // Right triangle (0,0),(1,0),(0,1) in z=0: λ₁ = 1−x−y, λ₂ = x, λ₃ = y.
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let (u, v) = initial_basis(&p);
        assert_eq!(u, [1.0, 0.0, 0.0]);
        assert!((v[1] - 1.0).abs() < 1e-15);
        let e = build(&p, u, v, f64::INFINITY);
        let want = [[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]];
        for j in 0..3 {
            for l in 0..2 {
                assert!((e.b[j][l] - want[j][l]).abs() < 1e-12);
            }
        }
        assert!((e.area - 0.5).abs() < 1e-15);
    }

    #[test]
    fn clamp_bounds_singular_values() {
        // A sliver: huge gradient across its thin direction.
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1e-4, 0.0]];
        let (u, v) = initial_basis(&p);
        let raw = beta(&p, &u, &v);
        assert!(raw.singular_values().max() > 1e3);
        assert!((beta_max_singular(&p, &u, &v) / raw.singular_values().max() - 1.0).abs() < 1e-6);
        let zeta = 10.0;
        let c = clamp_beta(raw, zeta);
        assert!(c.singular_values().max() <= zeta * (1.0 + 1e-12));
        // Re-centred gradients keep Σ b_j = 0.
        let e = build(&p, u, v, zeta);
        for l in 0..2 {
            assert!((e.b[0][l] + e.b[1][l] + e.b[2][l]).abs() < 1e-12);
        }
        // Their singular values stay bounded too (projection cannot increase them).
        let g = nalgebra::Matrix3x2::from_fn(|j, l| e.b[j][l]);
        assert!(g.singular_values().max() <= zeta * (1.0 + 1e-9));
        // A well-shaped triangle is untouched by the clamp.
        let q = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.8, 0.0]];
        let (u, v) = initial_basis(&q);
        assert_eq!(clamp_beta(beta(&q, &u, &v), 100.0), beta(&q, &u, &v));
    }
}
