//! Morton ordering of the input (a locality-preserving order, not from the thesis): vertices
//! and faces sorted along a Z-order curve so that neighbours sit close in memory.

/// 3 × 21-bit Morton code of a point in a bounding box.
fn morton(p: &[f64; 3], lo: &[f64; 3], inv: &[f64; 3]) -> u64 {
    let spread = |x: u64| {
        let mut x = x & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    let q = |i: usize| (((p[i] - lo[i]) * inv[i]).clamp(0.0, 1.0) * 2_097_151.0) as u64;
    spread(q(0)) | spread(q(1)) << 1 | spread(q(2)) << 2
}

/// Vertices and faces sorted along a Morton curve. Returns, per input vertex, its index in
/// the sorted soup, and the sorted soup (faces refer to sorted vertices). Inputs that are
/// not finite or out of range are passed through for `Mesh::from_triangles` to refuse.
pub(super) fn spatial_order(
    positions: &[[f64; 3]],
    faces: &[[i64; 3]],
) -> (Vec<u32>, Vec<[f64; 3]>, Vec<[i64; 3]>) {
    let n = positions.len();
    let ok = positions.iter().all(|p| p.iter().all(|x| x.is_finite()))
        && faces
            .iter()
            .all(|f| f.iter().all(|&i| i >= 0 && (i as usize) < n));
    if !ok {
        return ((0..n as u32).collect(), positions.to_vec(), faces.to_vec());
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in positions {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    let inv = [0, 1, 2].map(|i| {
        if hi[i] > lo[i] {
            1.0 / (hi[i] - lo[i])
        } else {
            0.0
        }
    });
    let mut vs: Vec<(u64, u32)> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| (morton(p, &lo, &inv), i as u32))
        .collect();
    vs.sort_unstable();
    let mut order = vec![0u32; n];
    for (k, &(_, i)) in vs.iter().enumerate() {
        order[i as usize] = k as u32;
    }
    let spos: Vec<[f64; 3]> = vs.iter().map(|&(_, i)| positions[i as usize]).collect();
    let mut fs: Vec<(u64, usize)> = faces
        .iter()
        .enumerate()
        .map(|(fi, f)| {
            let c =
                [0, 1, 2].map(|a| f.iter().map(|&i| positions[i as usize][a]).sum::<f64>() / 3.0);
            (morton(&c, &lo, &inv), fi)
        })
        .collect();
    fs.sort_unstable();
    let sfaces = fs
        .iter()
        .map(|&(_, fi)| faces[fi].map(|i| order[i as usize] as i64))
        .collect();
    (order, spos, sfaces)
}
