//! Forces, the tensile/compressive split and the separation tensor (thesis §3.3–3.4).

use crate::element::Element;
use crate::tensor::{add3, eig2, m_outer, Sym2, Sym3};

/// Force on corner j of a triangle from its stress σ (eq. 3.1). At rest Σ_j p_j β_jl is
/// column l of E, so eq. 3.1 reduces to f_j = −A · E · σ · b_j (a world-space vector).
#[inline]
pub fn corner_force(e: &Element, s: &Sym2, j: usize) -> [f64; 3] {
    let b = e.b[j];
    let a = -(e.area);
    let x = a * (s[0] * b[0] + s[1] * b[1]);
    let y = a * (s[1] * b[0] + s[2] * b[1]);
    [e.u[0] * x + e.v[0] * y, e.u[1] * x + e.v[1] * y, e.u[2] * x + e.v[2] * y]
}

/// σ⁺ = Σ max(0, λ_k) n_k n_kᵀ and σ⁻ = Σ min(0, λ_k) n_k n_kᵀ (eqs. 3.4–3.5).
pub fn split(s: &Sym2) -> (Sym2, Sym2) {
    let (l1, l2, n) = eig2(s);
    let m = |l: f64, n: [f64; 2]| [l * n[0] * n[0], l * n[0] * n[1], l * n[1] * n[1]];
    let n2 = [-n[1], n[0]];
    let mut plus = [0.0; 3];
    let mut minus = [0.0; 3];
    for (l, nk) in [(l1, n), (l2, n2)] {
        let t = m(l, nk);
        let dst = if l > 0.0 { &mut plus } else { &mut minus };
        for i in 0..3 {
            dst[i] += t[i];
        }
    }
    (plus, minus)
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
        self.add_corner(&corner_force(e, &p, j), &corner_force(e, &m, j));
    }
    pub fn finish(mut self) -> Sym3 {
        add3(&mut self.sum, &m_outer(&self.fp), -0.5);
        add3(&mut self.sum, &m_outer(&self.fm), 0.5);
        self.sum
    }
}
