//! Forces, the tensile/compressive split and the separation tensor (thesis §3.3–3.4).

use super::element::Element;
use crate::math::{add3, m_outer, Sym2, Sym3};

/// Force on corner j of a triangle from its stress σ (eq. 3.1). At rest Σ_j p_j β_jl is
/// column l of E, so eq. 3.1 reduces to f_j = −A · E · σ · b_j (a world-space vector).
#[inline(always)]
pub fn corner_force(e: &Element, s: &Sym2, j: usize) -> [f64; 3] {
    let b = e.b[j];
    let a = -(e.area);
    let x = a * (s[0] * b[0] + s[1] * b[1]);
    let y = a * (s[1] * b[0] + s[2] * b[1]);
    [
        e.u[0] * x + e.v[0] * y,
        e.u[1] * x + e.v[1] * y,
        e.u[2] * x + e.v[2] * y,
    ]
}

/// σ⁺ = Σ max(0, λ_k) n_k n_kᵀ and σ⁻ = Σ min(0, λ_k) n_k n_kᵀ (eqs. 3.4–3.5).
/// Pure tension or pure compression needs no eigenvectors; in the mixed case
/// σ⁺ = λ₁ n₁n₁ᵀ and σ⁻ = σ − σ⁺.
pub fn split(s: &Sym2) -> (Sym2, Sym2) {
    let [a, b, c] = *s;
    let mean = 0.5 * (a + c);
    let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (l1, l2) = (mean + r, mean - r);
    if l2 >= 0.0 {
        return (*s, [0.0; 3]);
    }
    if l1 <= 0.0 {
        return ([0.0; 3], *s);
    }
    // Eigenvector of λ₁ from the better-conditioned row of (σ − λ₁ I).
    let (x, y) = if a >= c { (l1 - c, b) } else { (b, l1 - a) };
    let k = l1 / (x * x + y * y);
    let plus = [k * x * x, k * x * y, k * y * y];
    (plus, [a - plus[0], b - plus[1], c - plus[2]])
}

/// Accumulates one node's separation tensor (eq. 3.3) from the tensile and compressive
/// forces of its corners: ς = ½(−m(F⁺) + Σ m(f⁺) + m(F⁻) − Σ m(f⁻)).
#[derive(Default)]
pub struct SeparationAcc {
    fp: [f64; 3],
    fm: [f64; 3],
    sum: Sym3,
}

impl SeparationAcc {
    #[inline]
    pub fn add_corner(&mut self, fplus: &[f64; 3], fminus: &[f64; 3]) {
        for i in 0..3 {
            self.fp[i] += fplus[i];
            self.fm[i] += fminus[i];
        }
        add3(&mut self.sum, &m_outer(fplus), 0.5);
        add3(&mut self.sum, &m_outer(fminus), -0.5);
    }
    /// Adds corner j of a triangle with stress σ.
    #[inline]
    pub fn add_element_corner(&mut self, e: &Element, s: &Sym2, j: usize) {
        let (p, m) = split(s);
        self.add_split_corner(e, &p, &m, j);
    }
    /// Adds corner j of a triangle whose stress is already split into σ⁺, σ⁻.
    #[inline(always)]
    pub fn add_split_corner(&mut self, e: &Element, plus: &Sym2, minus: &Sym2, j: usize) {
        let fp = corner_force(e, plus, j);
        for i in 0..3 {
            self.fp[i] += fp[i];
        }
        add3(&mut self.sum, &m_outer(&fp), 0.5);
        if minus.iter().any(|&x| x != 0.0) {
            let fm = corner_force(e, minus, j);
            for i in 0..3 {
                self.fm[i] += fm[i];
            }
            add3(&mut self.sum, &m_outer(&fm), -0.5);
        }
    }
    #[inline(always)]
    pub fn finish(mut self) -> Sym3 {
        add3(&mut self.sum, &m_outer(&self.fp), -0.5);
        add3(&mut self.sum, &m_outer(&self.fm), 0.5);
        self.sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_recombines_and_separates_signs() {
        for s in [
            [1.0, 0.0, 2.0],
            [-1.0, 0.2, -3.0],
            [1.0, 0.5, -1.0],
            [0.2, 0.9, 0.1],
            [-0.5, 0.3, 2.0],
        ] {
            let (p, m) = split(&s);
            for i in 0..3 {
                assert!((p[i] + m[i] - s[i]).abs() < 1e-12);
            }
            let (p1, p2, _) = crate::math::eig2(&p);
            let (m1, m2, _) = crate::math::eig2(&m);
            assert!(p2 > -1e-12 && p1 > -1e-12, "σ⁺ is positive semi-definite");
            assert!(m1 < 1e-12 && m2 < 1e-12, "σ⁻ is negative semi-definite");
        }
        // [[1, .5], [.5, −1]]: λ = ±√1.25.
        let (p, _) = split(&[1.0, 0.5, -1.0]);
        let (l1, _, _) = crate::math::eig2(&p);
        assert!((l1 - 1.25f64.sqrt()).abs() < 1e-12);
    }
}
