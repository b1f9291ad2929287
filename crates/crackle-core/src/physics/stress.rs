//! Forces, the tensile/compressive split and the separation tensor (thesis §3.3–3.4).

use super::element::Element;
use crate::math::{add3, m_outer, m_outer_scaled, norm, Sym2, Sym3};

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

/// A corner's share of eq. 3.3: its force f (eq. 3.1) and k = 1/|f| (0 where |f| = 0), so
/// m(f) = f fᵀ k. The square root and division, most of a corner's cost, are taken once per
/// face in the separation refresh's face pass, not in the node sums.
pub type CornerTerm = [f64; 4];

/// Corner j's term for the stress part s (σ⁺ or σ⁻) of a triangle.
#[inline(always)]
pub fn corner_term(e: &Element, s: &Sym2, j: usize) -> CornerTerm {
    let f = corner_force(e, s, j);
    let n = norm(&f);
    [f[0], f[1], f[2], if n == 0.0 { 0.0 } else { 1.0 / n }]
}

/// Accumulates one node's separation tensor (eq. 3.3) from the tensile and compressive
/// forces of its corners: ς = ½(−m(F⁺) + Σ m(f⁺) + m(F⁻) − Σ m(f⁻)).
///
/// A zero term (k = 0) adds ±0 to the sum, which leaves every entry as it was (the entries
/// start at +0 and a sum in round-to-nearest is −0 only when both operands are): the sums are
/// the bits of skipping it, as `m_outer` does.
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
        self.add_plus(&corner_term(e, plus, j));
        if has_minus(minus) {
            self.add_minus(&corner_term(e, minus, j));
        }
    }
    /// Adds a tensile corner term f⁺.
    #[inline(always)]
    pub fn add_plus(&mut self, t: &CornerTerm) {
        let f = [t[0], t[1], t[2]];
        for (a, x) in self.fp.iter_mut().zip(f) {
            *a += x;
        }
        add3(&mut self.sum, &m_outer_scaled(&f, t[3]), 0.5);
    }
    /// Adds a compressive corner term f⁻.
    #[inline(always)]
    pub fn add_minus(&mut self, t: &CornerTerm) {
        let f = [t[0], t[1], t[2]];
        for (a, x) in self.fm.iter_mut().zip(f) {
            *a += x;
        }
        add3(&mut self.sum, &m_outer_scaled(&f, t[3]), -0.5);
    }
    #[inline(always)]
    pub fn finish(mut self) -> Sym3 {
        add3(&mut self.sum, &m_outer(&self.fp), -0.5);
        add3(&mut self.sum, &m_outer(&self.fm), 0.5);
        self.sum
    }
}

/// Whether σ⁻ has a nonzero entry: a corner adds f⁻ only then (eq. 3.3).
#[inline(always)]
pub fn has_minus(minus: &Sym2) -> bool {
    minus.iter().any(|&x| x != 0.0)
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
